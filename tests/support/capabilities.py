"""What this machine lets a test process do (a missing capability is a skip, never a pass)."""
import os
import threading


def may_sched_fifo() -> bool:
    """Does this process have what SCHED_FIFO needs (CAP_SYS_NICE, an RT budget)? Tried on a
    thread of its own and put back at once."""
    ok = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError:
            ok.append(False)
            return
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        ok.append(True)
    th = threading.Thread(target=probe)
    th.start()
    th.join()
    return ok[0]

"""ROS domain ids of the tests: TDCQP_DOMAIN_BASE (default 40) + a small offset per test, so
that two test runs on one machine (two checkouts, CI beside a developer) do not hear each other."""
import os


def domain(offset: int) -> str:
    """The ROS_DOMAIN_ID for a test's graph: base + offset (offset 0..9)."""
    assert 0 <= offset <= 9, offset
    return str(int(os.environ.get("TDCQP_DOMAIN_BASE", "40")) + offset)

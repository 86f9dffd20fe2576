"""tdcqp_bench: the budgets of the stack measured (`tdcqp bench`), the floor under the graph
figures (floor.py) and the inner node's callback bench (tick_bench.py).  It depends on the
launcher and the nodes; nothing of theirs depends on it (`tdcqp bench` is found through the
`tdcqp.commands` entry point)."""

# tdcqp: the two commands are `make demo` and `make test` (README.md).
SHELL := /bin/bash
.DEFAULT_GOAL := help
OUT ?= out
RUN := tools/run

.PHONY: help setup build test demo bench clean
help:
	@echo "make demo   set up, build, run the paper's headline scenario (S4, TDC-QP vs TDC vs NMPC) -> $(OUT)/demo"
	@echo "make test   set up, build, run every test"
	@echo "make bench  set up, build, measure every budget (NMPC, inner loop, simulator, graph, cold start) -> $(OUT)/bench/bench.json"
	@echo "make setup | build | clean"

setup:
	@tools/setup.sh

build: setup
	@mkdir -p ros_ws/log && tools/build.sh

# every test folder (pytest.ini's testpaths: src/<pkg>/test/ and tests/integration/)
test: build
	$(RUN) python -m pytest -q -p no:cacheprovider

demo: build
	$(RUN) tdcqp demo --out $(OUT)/demo

bench: build
	$(RUN) tdcqp bench --out $(OUT)/bench --docs docs/benchmarks.md

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log

# tdcqp: the two commands are `make demo` and `make test` (README.md).
SHELL := /bin/bash
.DEFAULT_GOAL := help
OUT ?= out
RUN := tools/run

.PHONY: help setup build test demo bench clean
help:
	@echo "make demo   set up, build, run the paper's headline scenario (S4, TDC-QP vs TDC vs NMPC) -> $(OUT)/demo"
	@echo "make test   set up, build, run every test"
	@echo "make bench  set up, build, print the simulator, NMPC and inner-loop timings"
	@echo "make setup | build | clean"

setup:
	@tools/setup.sh

build: setup
	@mkdir -p ros_ws/log && tools/build.sh

test: build
	$(RUN) python -m pytest tests -q -p no:cacheprovider

demo: build
	$(RUN) tdcqp demo --out $(OUT)/demo

bench: build
	$(RUN) python bench/bench_sim.py
	$(RUN) python bench/bench_nmpc.py
	$(RUN) python bench/bench_inner.py

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log

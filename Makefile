# DenseLiDAR downstream suite. `make run` and `make test` work on a fresh machine: they install first.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# open3d ships a CUDA build (`open3d`) and a CPU build (`open3d-cpu`) under two names: install one.
OPEN3D ?= $(shell command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1 && echo open3d || echo open3d-cpu)
# Debian packages: libusb for open3d; GL/X client libraries for pyorbslam3 on a bare system.
APT_PACKAGES := libusb-1.0-0 libgl1 libegl1 libopengl0 libglx0 libx11-6 libxext6 libsm6 libice6
# Large temporaries stay off fresh mmaps (see REFERENCE.md section 3); used for benchmarks.
BENCH_ENV := GLIBC_TUNABLES=glibc.malloc.mmap_threshold=268435456:glibc.malloc.trim_threshold=1073741824

.PHONY: install test run bench lint clean

install: $(STAMP)

$(STAMP): pyproject.toml Makefile
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing Debian packages: $$missing"; \
	    (apt-get install -y -q $$missing || (apt-get update -q && apt-get install -y -q $$missing)) >/dev/null; \
	  else echo "warning: missing Debian packages (run as root to install): $$missing" >&2; fi; \
	fi
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip >/dev/null
	# torch first, pinned, so no CUDA build of several GB is pulled by the range in pyproject.toml
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[dev,onnx,$(OPEN3D)]"
	touch $(STAMP)

lint: install
	$(PY) -m ruff check pipeline detection slam tests

test: install lint
	OMP_NUM_THREADS=2 $(PY) -m pytest -q

# The main job: F-PointNet on sparse LiDAR vs DenseLiDAR depth (with and without post-processing), KITTI AP_3D
# (R40), on the embedded synthetic world (rendered on first use into data/synth/), with the shipped completion
# and detector weights (pipeline/weights/: three training seeds per input); --train would train them first.
run: install
	$(VENV)/bin/pipeline run detection --split val --workers 2

bench: install
	mkdir -p results
	$(BENCH_ENV) $(VENV)/bin/pipeline bench run --out results/bench.json

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache

# The two commands of the README: `make demo` and `make test`.
# Both create .venv with Python 3.12 on first use (ROS 2 Jazzy's Python; its rclpy wheels exist
# for CPython 3.12 only), found on PATH or under pyenv.

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
SHELL   := /bin/bash
# Every ROS 2 process started from here stays on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: demo test lint venv clean bench

venv: $(STAMP)

# The ROS 2 interfaces PyPI has no wheels for, generated and compiled into the venv (docs/ros2.md).
ROS_INTERFACES := .ci/generate-ros-interfaces robot/ros2/interfaces/build.py \
                  $(wildcard robot/ros2/interfaces/*/msg/* robot/ros2/interfaces/*/srv/* robot/ros2/interfaces/*/action/*)

$(STAMP): pyproject.toml setup.py .ci/install-pybullet $(ROS_INTERFACES)
	@PY312="$$(bash .ci/find-python312)" || exit 1; \
	if [ ! -x $(PY) ]; then echo "creating $(VENV) with $$PY312"; "$$PY312" -m venv $(VENV) || exit 1; fi
	$(PY) -m pip install --upgrade pip setuptools wheel >/dev/null
	$(PY) -m pip install 'numpy>=1.26'
	bash .ci/install-pybullet $(PY)
	$(PY) -m pip install -e '.[test]'
	bash .ci/generate-ros-interfaces $(PY)
	@touch $(STAMP)

demo: $(STAMP)
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-61} $(VENV)/bin/anticipate demo --out demo_out

# ruff (pyflakes, pycodestyle, isort, bugbear, pyupgrade) and mypy, configured in pyproject.toml.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	bash .ci/typecheck $(PY)

test: lint
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-62} $(PY) -m pytest -q tests

bench: $(STAMP)
	$(VENV)/bin/anticipate bench perf

clean:
	rm -rf $(VENV) .pytest_cache .typecheck demo_out

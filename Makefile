# The README's two commands. Each creates the pinned environment (.venv from environment.lock)
# when it is absent or the lock changed, and costs nothing extra when it is present.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# the optional packages of --track / train.track (algorithms/tracking.py)
TRACKING := $(VENV)/.tracking-installed
# installs them when the config the snakemake arguments name sets train.track
IF_TRACKING = if $(PY) -m algorithms.tracking asks $(1); then $(MAKE) --no-print-directory tracking; fi
FIND_LINKS := $(if $(wildcard /opt/wheels),--find-links /opt/wheels,)
CORES ?= 2
# more snakemake arguments of tables, figures and all, e.g. ARGS="--configfile my.yaml"
ARGS ?=
# the config `make status` reads
CONFIG ?= config/config.yaml

.PHONY: test tables figures all smoke lint report status tracking

$(STAMP): environment.lock
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check $(FIND_LINKS) -r environment.lock
	touch $@

$(TRACKING): environment-tracking.lock $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check $(FIND_LINKS) -r environment-tracking.lock
	touch $@

tracking: $(TRACKING)

# pytest-xdist workers of `make test` (auto: one per core; 0 runs the suite in this process)
TEST_WORKERS ?= auto

# the tests include tracking's (tests/test_tracking.py), so its packages too. loadfile: a test
# file runs whole on one worker, so a module fixture (a trained grid) is made once; loadgroup's
# xdist_group marks do nothing under pytest 9.2 (xdist 3.8 renames item._nodeid, 9.2 reads _id).
# --no-loadscope-reorder: files go out longest first, as tests/conftest.py orders them
test: $(STAMP) $(TRACKING)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder --durations=25

# after a killed Snakemake: its stale directory lock goes first (workflow/scripts/stale_lock.py),
# and the profile's rerun-incomplete reruns its unfinished jobs, which resume from checkpoints
tables figures all: $(STAMP)
	$(call IF_TRACKING,$(ARGS))
	$(PY) -m workflow.scripts.stale_lock $(ARGS)
	$(VENV)/bin/snakemake --cores $(CORES) $@ $(ARGS)

status: $(STAMP)   # where the grid stands: finished, running (ETA), paused, failed, missing
	$(PY) -m analysis.status --configfile $(CONFIG)

report: $(STAMP)   # one HTML page of whatever exists under the config's results folder
	$(VENV)/bin/snakemake --cores 1 report --forcerun report

smoke: $(STAMP)
	$(call IF_TRACKING,--configfile config/smoke.yaml)
	$(PY) -m workflow.scripts.stale_lock
	$(VENV)/bin/snakemake all --cores $(CORES) --configfile config/smoke.yaml
	$(VENV)/bin/snakemake check_outputs -f --cores 1 --configfile config/smoke.yaml

lint: $(STAMP)
	$(VENV)/bin/snakemake --lint

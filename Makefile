# The README's two commands. Each creates the pinned environment (.venv from environment.lock)
# when it is absent or the lock changed, and costs nothing extra when it is present.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
FIND_LINKS := $(if $(wildcard /opt/wheels),--find-links /opt/wheels,)
CORES ?= 2

.PHONY: test tables figures all smoke lint report

$(STAMP): environment.lock
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check $(FIND_LINKS) -r environment.lock
	touch $@

test: $(STAMP)
	$(PY) -m pytest -q

tables figures all: $(STAMP)
	$(VENV)/bin/snakemake --cores $(CORES) $@

report: $(STAMP)   # one HTML page of whatever exists under the config's results folder
	$(VENV)/bin/snakemake --cores 1 report --forcerun report

smoke: $(STAMP)
	$(VENV)/bin/snakemake all --cores $(CORES) --configfile config/smoke.yaml
	$(VENV)/bin/snakemake check_outputs -f --cores 1 --configfile config/smoke.yaml

lint: $(STAMP)
	$(VENV)/bin/snakemake --lint

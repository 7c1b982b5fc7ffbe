# Everything a reviewer or CI needs: the venv is created and filled from the
# lock file on first use, so `make test` and `make reproduce` work on a fresh clone.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv test reproduce compare bench clean check

venv: $(STAMP)

$(STAMP): requirements.lock pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip==26.3"
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

reproduce: $(STAMP)
	$(PY) -m pipeline reproduce $(if $(FORCE),--force,)

compare: $(STAMP)
	$(PY) -m pipeline compare

bench: $(STAMP)
	$(PY) -m pipeline bench

clean:
	rm -rf artifacts/case1 artifacts/case2 artifacts/manifest.json artifacts/report.md artifacts/claims.csv

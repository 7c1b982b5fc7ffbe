# Everything a reviewer or CI needs: the venv is created and filled from the
# lock file on first use, so `make test` and `make reproduce` work on a fresh clone.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv test test-slow test-path reproduce compare reference-check bench spread clean check

venv: $(STAMP)

$(STAMP): requirements.lock pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip==26.3"
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

# The default selection skips tests marked slow or fuzz (pyproject addopts); test-slow runs only those.
test: $(STAMP)
	$(PY) -m pytest

test-slow: $(STAMP)
	$(PY) -m pytest -m "slow or fuzz"

# The solving tests (LMIs, syntheses) on another floating-point path: the tests assert outcomes (a
# re-checked certificate, a bound), so they must pass whichever path the numerics take.
CORETYPE ?= Prescott
test-path: $(STAMP)
	OPENBLAS_CORETYPE=$(CORETYPE) $(PY) -m pytest tests/lmi tests/synthesis

# The pipeline's own exit status (2 input, 3 infeasible, 4 environment, 1 bug: pipeline/cli.py) is
# printed as the last line on failure and is the status make reports ("Error N"); make itself exits 2.
RUN_PIPELINE = rc=0; $(PY) -m pipeline $(1) || rc=$$?; \
	if [ $$rc -ne 0 ]; then echo "pipeline exit status: $$rc" >&2; fi; exit $$rc

reproduce: $(STAMP)
	@$(call RUN_PIPELINE,reproduce $(if $(FORCE),--force,) $(if $(CASES),--cases $(CASES),) $(if $(OUT),--out $(OUT),))

compare: $(STAMP)
	@$(call RUN_PIPELINE,compare)

# A reference made by other code than the checkout's is stale: exit 1, each stale stage printed.
reference-check: $(STAMP)
	@$(call RUN_PIPELINE,reference --check)

check: $(STAMP)
	@$(call RUN_PIPELINE,check $(FILE))

bench: $(STAMP)
	$(PY) -m pipeline bench

# How much every artifact moves with the floating-point path alone (bench/spread.py): several cold runs.
spread: $(STAMP)
	$(PY) bench/spread.py

clean:
	rm -rf artifacts/case1 artifacts/case2 artifacts/manifest.json artifacts/report.md artifacts/report.html \
		artifacts/DATA.md artifacts/claims.csv artifacts/.lock artifacts/.lfc-temps artifacts/compare_mismatches.csv

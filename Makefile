# The two commands (README "Two commands"). Each sets up what it needs first
# (scripts/setup.sh: system libraries, then the package at the versions of
# requirements.lock), and skips that when nothing it depends on changed.
PY ?= python3
SETUP := .setup.stamp

.PHONY: repro test lock

repro: $(SETUP)  ## the main job: dvc repro on the embedded default dataset
	$(PY) -m dvc repro

test: $(SETUP)   ## the test suite
	$(PY) -m pytest -q

lock:            ## re-pin requirements.lock to what is installed now (after the tests pass)
	$(PY) scripts/lock.py

$(SETUP): pyproject.toml requirements.lock scripts/setup.sh
	PY=$(PY) bash scripts/setup.sh
	touch $@

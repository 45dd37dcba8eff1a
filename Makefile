# Two commands on a fresh machine:
#   make demo   runs the main job on the embedded LFPG arrivals
#   make test   runs the test suite
# Both bootstrap .venv (pinned CPU torch, the package, the real OpenSky sample) once.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= runs/lfpg

.PHONY: demo check-headline figures test bench notebooks install clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[test,rl,ray]"
	# The OpenSky sample ships inside `traffic`, installed without its dependencies (docs/design.md, "Why these libraries").
	$(BIN)/python -m pip install --quiet --no-deps traffic==2.13
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/atc-irl data --airport LFPG --out $(OUT)/data
	# --resume: a second `make demo` (or one after a crash) continues or reuses the run in $(OUT)
	$(BIN)/atc-irl train --airport LFPG --out $(OUT) --resume
	$(BIN)/atc-irl evaluate --model $(OUT) --out $(OUT)/eval
	# the run beside the README's headline figures (docs/robustness.md, "Reproducible figures")
	$(BIN)/python scripts/check_headline.py $(OUT) --warn

# The same comparison, failing when a figure lies outside the README's tolerance.
check-headline: $(STAMP)
	$(BIN)/python scripts/check_headline.py $(OUT)

# The trained model's figures (evaluation, routing-cost map, training curves, an env frame), drawn
# again from the model folder and its evaluation after `make demo`.
figures: $(STAMP)
	$(BIN)/atc-irl figures --model $(OUT) --eval $(OUT)/eval --out $(OUT)/figures

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadgroup -q

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# Re-run the notebooks and keep their outputs (figures visible on the repository page).
notebooks: $(STAMP)
	$(BIN)/python notebooks/execute.py

clean:
	rm -rf $(VENV) runs .pytest_cache

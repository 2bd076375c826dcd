# tbmdyn: the two commands of the Quick start are `make report` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: report test lint bench mutation schemas docs clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,docs]'
	touch $(STAMP)

report: $(STAMP)
	$(BIN)/tbmdyn report -o report
	@echo "open report/index.html"

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder --durations=25
	$(BIN)/ruff check src tests benchmarks

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

# The JSON Schemas of the --json documents (docs/schemas/), generated from tbmdyn/cli/schemas.py.
schemas: $(STAMP)
	$(BIN)/python -m tbmdyn.cli.schemas docs/schemas
# The API reference (MkDocs + mkdocstrings, mkdocs.yml): build/docs/index.html; strict: a warning fails it.
docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir build/docs
	@echo "open build/docs/index.html"

bench: $(STAMP)
	bash benchmarks/setup.sh
	$(BIN)/python -m benchmarks.run

# Mutation testing of the physics core ([tool.mutmut] in pyproject.toml): not part of `make test`.
# About 40 min on 2 cores; prints the score and the surviving mutants (`mutmut show NAME` shows one).
# On a busy machine `make mutation MUTATION_SAMPLE=0.15` runs and scores a seeded sample of the mutants.
MUTATION_SEED ?= 18
mutation: $(STAMP)
	$(BIN)/python -m pip install --quiet 'mutmut>=3.2'
ifdef MUTATION_SAMPLE
	$(BIN)/python -m benchmarks.mutation_score --sample $(MUTATION_SAMPLE) --seed $(MUTATION_SEED)
else
	$(BIN)/mutmut run --max-children 2 || true
	$(BIN)/python -m benchmarks.mutation_score
endif

clean:
	rm -rf $(VENV) report build *.egg-info mutants

# shapeflow: documentation and tests.
#   make docs       build the documentation into docs/_build/html (open docs/_build/html/index.html, works offline)
#   make docs-fast  the same without executing the tutorials (text, API and CLI only)
#   make docs-clean remove the build, its notebook cache and the generated API pages
#   make test       the README's test command (slow tests deselected)
#   make test-slow  the slow tests (CI runs them too; they include the strict docs build)

PYTHON ?= $(if $(wildcard .venv/bin/python),.venv/bin/python,python3)
SPHINXOPTS ?= -W --keep-going -n
DOCS_OUT ?= docs/_build/html

.PHONY: docs docs-fast docs-clean test test-slow

docs:
	$(PYTHON) -m sphinx -b html $(SPHINXOPTS) -d docs/_build/doctrees docs $(DOCS_OUT)
	@echo "documentation: $(DOCS_OUT)/index.html"

docs-fast:
	SHAPEFLOW_DOCS_EXECUTE=off $(PYTHON) -m sphinx -b html $(SPHINXOPTS) -d docs/_build/doctrees-fast docs docs/_build/html-fast
	@echo "documentation without executed tutorials: docs/_build/html-fast/index.html"

docs-clean:
	rm -rf docs/_build docs/api

test:
	$(PYTHON) -m pytest

test-slow:
	$(PYTHON) -m pytest -m slow

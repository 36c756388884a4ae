# RollerPath: `make run` opens the app, `make test` runs the whole suite headless.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test lint bench package screenshots clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

run: $(STAMP)
	$(PY) -m app

test: $(STAMP)
	$(PY) -m ruff check app tests
	$(PY) -m ruff format --check app tests
	$(VENV)/bin/lint-imports
	$(PY) -m mypy app/core app/commands
	QT_QPA_PLATFORM=offscreen $(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check app tests
	$(PY) -m ruff format --check app tests

bench: $(STAMP)
	$(PY) -m app bench

screenshots: $(STAMP)
	for f in startup help calibration homography tracking archive; do \
		QT_QPA_PLATFORM=offscreen $(PY) -m app screenshot $$f resources/screenshots/$$f.png || exit 1; \
	done

package: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,package]'
	$(PY) -m PyInstaller --noconfirm --clean --distpath dist --workpath build packaging/rollerpath.spec

clean:
	rm -rf build dist .pytest_cache

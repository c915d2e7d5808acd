# The README's two commands: `make demo` (the main job) and `make test`.
# Both set everything up first (.ci/setup): GL libraries and the virtual environment.
PY := .venv/bin/python
OUT ?= out

.PHONY: setup demo test lint docs reproduce results bench textures clean

setup:
	@bash .ci/setup

demo: setup
	$(PY) -m team demo --out $(OUT)/demo

# Three workers on the 2 cores: the networked team's tests wait on realtime robots for minutes
# with a core mostly idle, which a third worker fills (docs/performance.md: 304.6 s against 365.1 s).
test: setup lint
	MUJOCO_GL=egl $(PY) -m pytest -n 3 --dist loadfile --no-loadscope-reorder

# ruff (its rule set is pyproject.toml's [tool.ruff.lint]): part of make test, clean.
lint: setup
	.venv/bin/ruff check .

# The docs into site/ (mkdocs.yml); --strict turns every warning (a broken link, a missing
# page, a docstring mkdocstrings cannot read) into a failure. Offline: nothing is fetched.
docs: setup
	NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --quiet --site-dir site

reproduce: setup
	$(PY) -m team reproduce --out $(OUT)/reproduce

# docs/results.md (and its figures in docs/results/) from the finished reproduction above.
results: setup
	$(PY) docs/make_results.py $(OUT)/reproduce --command "make reproduce"

bench: setup
	$(PY) benchmarks/bench_sim.py
	$(PY) benchmarks/bench_gng.py
	$(PY) benchmarks/bench_team.py
	$(PY) benchmarks/bench_net.py --robots 5 --rounds 300

textures: setup
	$(PY) -m sim.textures

clean:
	rm -rf $(OUT) .pytest_cache site

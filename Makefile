# gltf-thumbs: `make help` lists the targets.
VENV ?= .venv
PY := $(VENV)/bin/python
CLI := $(VENV)/bin/gltf-thumbs
SETUP_STAMP := $(VENV)/.setup-done
CORPUS ?= ../shared/corpus
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: help setup demo test test-quick lint format bench clean

help: ## list the targets
	@grep -E '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  %-16s %s\n", $$1, $$2}'

$(SETUP_STAMP): pyproject.toml scripts/setup.sh tools/package.json
	VENV=$(VENV) bash scripts/setup.sh
	@touch $@

setup: $(SETUP_STAMP) ## venv, Python packages, OSMesa and npm tools (installs what is missing)

demo: setup ## convert the bundled example figure and render it into out/
	@mkdir -p out
	$(PY) -m gltf_thumbs.example out/figure.obj
	$(CLI) convert out/figure.obj -o out/figure.glb --lods 7,20,50 --split
	$(CLI) inspect out/figure.glb
	$(CLI) render out/figure.glb -o out/render --frames 12 --size 256

test: setup ## the whole test suite (validator, renderer and golden images included)
	$(PY) -m pytest -q

test-quick: setup ## the unit tests alone: no browser, OpenGL, corpus or slow tests (markers in pyproject.toml)
	$(PY) -m pytest -q -m "not browser and not gl and not corpus and not slow"

lint: setup ## ruff lint and format check
	$(VENV)/bin/ruff check gltf_thumbs tests bench
	$(VENV)/bin/ruff format --check gltf_thumbs tests bench

format: setup ## ruff format
	$(VENV)/bin/ruff format gltf_thumbs tests bench
	$(VENV)/bin/ruff check --fix gltf_thumbs tests bench

bench: setup ## time each stage and size each glb over the corpus
	$(PY) bench/bench_pipeline.py --corpus $(CORPUS)

.PHONY: bench-decompose
bench-decompose: setup ## decomposition vs the PSB human segmentations on the held-out psb/ models: RI error per model/category, leave-one-category-out, shuffle RI, s/model, the targets met/missed
	$(PY) bench/bench_decompose.py --corpus $(CORPUS)

.PHONY: fit-decompose
fit-decompose: setup ## re-derive the decomposition's fitted defaults on psb-train/ (bench/fit_decompose.json; ~30 min)
	$(PY) bench/fit_decompose.py --corpus $(CORPUS)

.PHONY: bench-decompose-joint
bench-decompose-joint: setup ## decomposition, joint objective: RI error and thumbnail silhouette IoU at LODs 7/20/50 per PSB model (~2 min)
	$(PY) bench/bench_decompose.py --corpus $(CORPUS) --joint ''

.PHONY: bench-batch
bench-batch: setup ## models/s of `batch` with 1, 2, N local workers and a loopback Dask cluster (corpus psb/)
	$(PY) bench/bench_batch.py --corpus $(CORPUS)

.PHONY: bench-quality
bench-quality: setup ## thumbnail fidelity vs QEM, gltfpack, CoACD, boxes, cylinders, and a real/ section with issue 13's targets (tables + plots + pictures in bench/_out/quality)
	VENV=$(VENV) EXTRAS=test,bench bash scripts/setup.sh  # the bench extras, PyOpenGL 3.1.10 again after them
	$(PY) bench/bench_quality.py --corpus $(CORPUS)

.PHONY: golden bench-render
golden: setup ## re-render golden/ (after an intended change of the geometry or the renderer), then review
	$(PY) tests/golden_cases.py
	@git status --short golden/ || true

bench-render: setup ## time a 12-frame 256 px turntable of 50-cylinder thumbnails (target: 1 s)
	$(PY) bench/bench_render.py

.PHONY: bench-size
bench-size: setup ## time and peak memory of convert against face count, 50 k to 13 M faces (plot in bench/_out/size)
	VENV=$(VENV) EXTRAS=test,bench bash scripts/setup.sh  # matplotlib for the plot
	$(PY) bench/bench_size.py

.PHONY: bench-colors
bench-colors: setup ## colour error (mean CIE76 dE) of the coloured real/ models' thumbnails, source colours vs the palette
	$(PY) bench/bench_colors.py --corpus $(CORPUS)

.PHONY: bench-gallery vendor-three
bench-gallery: setup ## time 10/50/100 turnable thumbnails on one gallery page in headless Chromium, and its memory
	$(PY) bench/bench_gallery.py

vendor-three: setup ## rebuild gltf_thumbs/gallery/web/vendor/three.bundle.js from the pinned npm three
	bash scripts/vendor_three.sh

.PHONY: profile-gallery
profile-gallery: setup ## where the 100-model bench gallery's load time goes (CDP trace tables; run bench-gallery first)
	$(PY) bench/profile_gallery.py --drag

clean: ## remove outputs (keeps the venv)
	rm -rf out tests/_failures bench/_out

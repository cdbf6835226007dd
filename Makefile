# Fresh machine: `make demo` runs the main job, `make test` runs the tests. Both install what they
# need into .venv (torch pinned to the local CPU build) and are safe to run again.
VENV   ?= .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SPECS  := $(sort $(wildcard specs/paper/*.yaml))
PYTEST_WORKERS ?= 2

.PHONY: install graphviz chromium demo test lint generated clean paper paper-quick paper-data weights

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first and pinned: a bare 'torch' would pull a multi-GB CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[runtime,onnx,openvino,tensorboard,cluster,test,dev]'
	touch $(STAMP)

graphviz:
	@command -v dot >/dev/null 2>&1 || { \
	  echo "Installing Graphviz (dot) from Debian's packages"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq graphviz >/dev/null; } || \
	  echo "warning: could not install Graphviz; figures will be written as .dot only"

# Headless Chromium renders the study report in its test (the test skips without it).
chromium:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || { \
	  echo "Installing Chromium from Debian's packages (for the report's browser test)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq chromium >/dev/null; } || \
	  echo "warning: could not install Chromium; the report's browser test will be skipped"

install: $(STAMP) graphviz

DEMO_DATA := build/demo/data/synth

# The main job on the built-in defaults: merge the paper's networks, draw them, make a small
# synthetic KITTI-like data set with its stereo targets and their quality report, then run a
# small study of the paper's four experiments and write its report.
demo: install
	$(BIN)/spdnnc merge $(SPECS) -o build/demo/model.py --graph build/demo/graph.json \
	  --emit-spec build/demo/merged.yaml --svg build/demo/contracted.svg
	$(BIN)/spdnnc explain $(SPECS)
	$(BIN)/spdnnc render $(SPECS) -o build/demo/figures
	$(BIN)/spdnnc data synth --out $(DEMO_DATA) --count 240 --seed 0
	$(BIN)/spdnnc data targets $(DEMO_DATA)
	$(BIN)/spdnnc data stats $(DEMO_DATA)
	$(BIN)/spdnnc experiment run experiments/demo.yaml --data $(DEMO_DATA) --out build/demo/study
	$(BIN)/spdnnc report build/demo/study -o build/demo/report.html
	@echo "demo outputs are in build/demo/ (model.py, graph.json, figures/, data/synth/, study/)"
	@echo "report: build/demo/report.html"

PAPER_DATA := build/paper/data4
PAPER_SEG  := build/paper/segdata4

# The full study of the paper (experiments/paper.yaml): 2,000 synthetic scenes of the current
# world (1,400 train / 400 val / 200 test; synth's disjoint seed streams, so no scene is one of
# the shipped models'), ten seeds of every arm, the ablation; the segmenter on 200 other
# scenes (seg: predicted). An estimate of ~30 h on 2 AVX2 cores in fp32 (~12 h with AMX bf16;
# docs/study.md): finished runs are skipped and an interrupted one resumes, so running it again
# continues the study, over as many sessions as it takes.
paper: paper-data
	$(BIN)/spdnnc experiment run experiments/paper.yaml --data $(PAPER_DATA) --out results/paper \
	  --ablation --seg-data $(PAPER_SEG)
	$(BIN)/spdnnc report results/paper -o results/paper/report.html
	@echo "report: results/paper/report.html"

# The same study sized to minutes (--quick: one seed, 2 epochs, 64 training samples), to try it.
paper-quick: paper-data
	$(BIN)/spdnnc experiment run experiments/paper.yaml --data $(PAPER_DATA) \
	  --out build/paper-quick --ablation --seg-data $(PAPER_SEG) --quick
	$(BIN)/spdnnc report build/paper-quick -o build/paper-quick/report.html
	@echo "report: build/paper-quick/report.html"

paper-data: install
	$(BIN)/spdnnc data synth --out $(PAPER_DATA) --count 2000 --seed 1 --jobs 2
	$(BIN)/spdnnc data targets $(PAPER_DATA) --jobs 2
	$(BIN)/spdnnc data synth --out $(PAPER_SEG) --count 200 --seed 100000 --jobs 2

WEIGHTS_DATA := build/wdata2
WSEG_DATA := build/wseg4
WEIGHTS_V4 := build/wdata4
WFT := --loss mse+rel+ssim --lr 0.001

# The shipped models in weights/ (resumable: run it again to continue): 4400 synthetic scenes;
# stage 1 trains with the MSE loss (16 / 10 epochs, ~30 min each on 2 cores with bf16), stage 2
# fine-tunes it with the default loss (10 / 8 epochs, ~1 h each on 2 AVX2 cores in fp32), the gray
# model a third stage at the default lr (10 epochs, ~40 min), a fourth under the plateau
# schedule until converged (14 epochs, ~50 min) and a fifth, as the fourth, with the log-ratio
# loss (12 epochs, ~45 min), then tools/ship.py writes each model's checkpoint, record and card;
# paper-gray is then fine-tuned on 3000 scenes of the version-4 world with exact depth targets
# until converged (16 epochs; 148 min beside the study, about 1 h estimated quiet), shipped in its place.
# Last the segmenter paper-segmenter (what `spdnnc predict paper-gray-seg` runs on a photo given
# no --seg): specs/seg/segmenter.yaml trained on its own 1500 scenes (synth version 4, seed
# 300000) for up to 15 epochs (~35 min on 2 AVX2 cores), shipped with its test mIoU beside two
# class priors. Then paper-gray-seg is fine-tuned on the version-4 scenes with the segmenter's
# labels as its second channel (what it gets on a photo), until converged (17 epochs, 91 min
# beside the study), and shipped in its place.
weights: install
	$(BIN)/spdnnc data synth --out $(WEIGHTS_DATA) --count 4400 --seed 7 --synth-version 2
	$(BIN)/spdnnc data targets $(WEIGHTS_DATA)
	BIN=$(BIN) tools/train_shipped.sh paper-gray gray $(WEIGHTS_DATA) 16 --loss mse
	BIN=$(BIN) tools/train_shipped.sh paper-gray-ft gray $(WEIGHTS_DATA) 10 $(WFT) \
	  --init build/weights/paper-gray/best.pt
	BIN=$(BIN) tools/train_shipped.sh paper-gray-ft2 gray $(WEIGHTS_DATA) 10 --loss mse+rel+ssim \
	  --init build/weights/paper-gray-ft/best.pt
	BIN=$(BIN) tools/train_shipped.sh paper-gray-ft3 gray $(WEIGHTS_DATA) 30 --loss mse+rel+ssim \
	  --schedule plateau --lr 0.0005 --patience 3 --init build/weights/paper-gray-ft2/best.pt
	BIN=$(BIN) tools/train_shipped.sh paper-gray-ft4 gray $(WEIGHTS_DATA) 30 --loss mse+log+ssim \
	  --schedule plateau --lr 0.0005 --patience 3 --init build/weights/paper-gray-ft3/best.pt
	$(PY) tools/ship.py paper-gray --run build/weights/paper-gray-ft4 --data $(WEIGHTS_DATA)
	$(BIN)/spdnnc data synth --out $(WEIGHTS_V4) --count 3000 --seed 200000 --synth-version 4
	$(BIN)/spdnnc data targets $(WEIGHTS_V4)
	BIN=$(BIN) tools/train_shipped.sh paper-gray-v4 gray $(WEIGHTS_V4) 30 --target exact \
	  --loss mse+log+ssim --schedule plateau --lr 0.0005 --patience 3 --init paper-gray
	$(PY) tools/ship.py paper-gray --run build/weights/paper-gray-v4 --data $(WEIGHTS_V4)
	BIN=$(BIN) tools/train_shipped.sh paper-gray-seg gray+seg $(WEIGHTS_DATA) 10 --loss mse
	BIN=$(BIN) tools/train_shipped.sh paper-gray-seg-ft gray+seg $(WEIGHTS_DATA) 8 $(WFT) \
	  --init build/weights/paper-gray-seg/best.pt
	$(PY) tools/ship.py paper-gray-seg --run build/weights/paper-gray-seg-ft --data $(WEIGHTS_DATA)
	$(BIN)/spdnnc data synth --out $(WSEG_DATA) --count 1500 --seed 300000
	BIN=$(BIN) tools/train_segmenter.sh $(WSEG_DATA) 15
	$(PY) tools/ship.py paper-segmenter --run build/weights/paper-segmenter --data $(WSEG_DATA)
	$(BIN)/spdnnc data labels $(WEIGHTS_V4) --model paper-segmenter -o $(WEIGHTS_V4)-seg
	BIN=$(BIN) tools/train_shipped.sh paper-gray-seg-v4 gray+seg $(WEIGHTS_V4)-seg 30 \
	  --target exact --loss mse+log+ssim --schedule plateau --lr 0.0005 --patience 3 \
	  --init paper-gray-seg
	$(PY) tools/ship.py paper-gray-seg --run build/weights/paper-gray-seg-v4 --data $(WEIGHTS_V4)-seg

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test: lint chromium
	$(BIN)/pytest -n $(PYTEST_WORKERS)

# Regenerate generated/ from specs/paper (golden files: SPDNN_UPDATE_GOLDEN=1 pytest).
generated: install
	$(PY) tools/regenerate.py

clean:
	rm -rf build .pytest_cache .mypy_cache .ruff_cache

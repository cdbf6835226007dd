#!/bin/sh
# Train (or resume) the shipped segmenter, weights/paper-segmenter (what `spdnnc predict
# paper-gray-seg photo.jpg` segments a photo with when no --seg map is given):
#   tools/train_segmenter.sh DATA EPOCHS [more spdnnc train options]
# The run folder is build/weights/paper-segmenter; re-running continues an interrupted run.
# Ship it with  python tools/ship.py paper-segmenter --run build/weights/paper-segmenter --data DATA
set -e
DATA=$1; EPOCHS=${2:-30}
shift 2
OUT=build/weights/paper-segmenter
BIN=${BIN:-.venv/bin}
RESUME=""; [ -f "$OUT/last.pt" ] && RESUME=--resume
$BIN/spdnnc train specs/seg/segmenter.yaml --data "$DATA" --out "$OUT" --input gray \
  --task segmentation --target exact --recipe default --epochs "$EPOCHS" --patience 4 --batch-size 8 --seed 0 \
  $RESUME "$@"

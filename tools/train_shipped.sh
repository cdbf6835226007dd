#!/bin/sh
# Train (or resume) one shipped model and ship it: tools/train_shipped.sh NAME INPUT DATA EPOCHS
#   tools/train_shipped.sh paper-gray gray build/wdata2 16
# The run folder is build/weights/NAME; re-running continues an interrupted run.
set -e
NAME=$1; INPUT=$2; DATA=$3; EPOCHS=${4:-16}
OUT=build/weights/$NAME
BIN=${BIN:-.venv/bin}
RESUME=""; [ -f "$OUT/last.pt" ] && RESUME=--resume
$BIN/spdnnc train specs/paper/net1.yaml specs/paper/net2.yaml specs/paper/net3.yaml \
  specs/paper/net4.yaml specs/paper/net5.yaml specs/paper/net6.yaml specs/paper/net7.yaml \
  specs/paper/net8.yaml --data "$DATA" --out "$OUT" --input "$INPUT" --target post \
  --recipe default --epochs $EPOCHS --patience 4 --batch-size 8 --seed 0 $RESUME
$BIN/python tools/ship.py "$NAME" --run "$OUT" --data "$DATA"

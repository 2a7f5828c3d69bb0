#!/bin/sh
# Writes data/policy_model: the default pipeline's policy (synth -> belief -> fit, every
# stage on its defaults, seed 0), used by the closed-loop tests and benchmarks. Run from the
# repository root after `pip install -e .`; about 10 minutes on 2 cores. model.json and
# gmm.npz are the model; config.json is the fit command's resolved configuration.
set -e
tmp=$(mktemp -d)
blindsearch synth --out "$tmp/dataset" --seed 0
blindsearch belief "$tmp/dataset" --out "$tmp/triples.parquet" --seed 0 --workers 2
blindsearch fit "$tmp/triples.parquet" --out "$tmp/model" --seed 0 --workers 2
mkdir -p data/policy_model
cp "$tmp/model/model.json" "$tmp/model/gmm.npz" "$tmp/model/config.json" data/policy_model/
rm -rf "$tmp"

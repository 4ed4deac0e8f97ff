#!/usr/bin/env python3
"""Run the reference kit's models in PyTorch itself on the inputs and fire masks of
crates/ncasense/tests/fixtures/crosscheck/kit_numpy.json (and the tiny models of tiny.json),
to show that the NumPy stand-in (tools/crosscheck_numpy.py) computes what PyTorch computes, and
to record PyTorch's own float32 outputs for the kit's models.

The module is the kit's layout of names: update = Sequential(Conv2d(C, 3C, 3, padding=1,
groups=C, bias=False), Conv2d(3C, H, 1), ReLU(), Conv2d(H, U, 1)), loaded with
safetensors.torch.load_file + load_state_dict(strict=True).

Writes crates/ncasense/tests/fixtures/crosscheck/kit_torch.json (same schema as kit_numpy.json,
float32 results) and prints the largest differences between PyTorch (float32 and float64) and
the NumPy fixtures.

Run: python3 tools/crosscheck_torch.py   (needs torch, safetensors, numpy; CPU is enough)
"""

import json
import os

import numpy as np
import torch
from safetensors.torch import load_file
from torch import nn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIXTURES = os.path.join(ROOT, "crates", "ncasense", "tests", "fixtures")
OUT = os.path.join(FIXTURES, "crosscheck")


class KitNCA(nn.Module):
    def __init__(self, layout, hidden_units):
        super().__init__()
        e, k, s, h = layout
        c = e + k + s + h
        self.layout = layout
        self.update = nn.Sequential(
            nn.Conv2d(c, 3 * c, 3, padding=1, groups=c, bias=False),
            nn.Conv2d(3 * c, hidden_units, 1),
            nn.ReLU(),
            nn.Conv2d(hidden_units, e + h, 1),
        )

    def step(self, x, fire, variant):
        """x [1, C, R, K]; fire [R, K] bool."""
        e, k, s, h = self.layout
        dx = self.update(x)
        mask = fire.to(x.dtype)[None, None]
        if variant == "relative":
            mask = mask * (x[:, e + k : e + k + 1] > 0).to(x.dtype)
        new = x.clone()
        new[:, :e] = x[:, :e] + dx[:, :e] * mask
        new[:, e + k + s :] = x[:, e + k + s :] + dx[:, e:] * mask
        return new


def initial(case, dtype):
    e, k, s, h = case["layout"]
    rows, cols, pitch = case["rows"], case["cols"], case["pitch"]
    x = torch.zeros(1, e + k + s + h, rows, cols, dtype=dtype)
    for i in range(rows):
        for j in range(cols):
            px = -cols * pitch / 2 + (j + 0.5) * pitch
            py = -rows * pitch / 2 + (i + 0.5) * pitch
            if case["variant"] == "absolute":
                x[0, 0, i, j], x[0, 1, i, j] = px, py
                if k:
                    x[0, e, i, j], x[0, e + 1, i, j] = px, py
    x[0, e + k] = torch.tensor(case["reading"], dtype=dtype).reshape(rows, cols)
    return x


def run(case, model_dir, dtype):
    sd = load_file(os.path.join(model_dir, case["model"]))
    hidden_units = sd["update.1.weight"].shape[0]
    m = KitNCA(case["layout"], hidden_units)
    m.load_state_dict(sd, strict=True)
    m = m.to(dtype)
    rows, cols = case["rows"], case["cols"]
    x = initial(case, dtype)
    frames = {}
    with torch.no_grad():
        for t, fire in enumerate(case["fires"]):
            x = m.step(x, torch.tensor(fire, dtype=torch.bool).reshape(rows, cols), case["variant"])
            frames[t + 1] = x[0].permute(1, 2, 0).reshape(-1).tolist()
    return frames


def estimate(state, case):
    e, k, s, h = case["layout"]
    rows, cols, pitch = case["rows"], case["cols"], case["pitch"]
    c = e + k + s + h
    x = np.array(state).reshape(rows, cols, c)
    agents, chosen = [], []
    for i in range(rows):
        for j in range(cols):
            a = [float(x[i, j, 0]), float(x[i, j, 1])]
            if case["variant"] == "relative":
                a[0] += -cols * pitch / 2 + (j + 0.5) * pitch
                a[1] += -rows * pitch / 2 + (i + 0.5) * pitch
            agents.append(a)
            if case["variant"] == "absolute" or x[i, j, e + k] > 0:
                chosen.append(a)
    return agents, (np.mean(chosen, axis=0).tolist() if chosen else None)


def worst(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def compare(fixture, model_dir):
    doc = json.load(open(os.path.join(OUT, fixture)))
    out_cases = []
    for case in doc["cases"]:
        f64 = run(case, model_dir, torch.float64)
        f32 = run(case, model_dir, torch.float32)
        d64 = max(worst(f64[fr["step"]], fr["state"]) for fr in case["frames"])
        d32 = max(worst(f32[fr["step"]], fr["state"]) for fr in case["frames"])
        print(f"{fixture} {case['name']}: torch f64 vs numpy {d64:.2e}, torch f32 vs numpy {d32:.2e}")
        assert d64 < 1e-9, "NumPy stand-in disagrees with PyTorch"
        agents, mean = estimate(f32[case["steps"]], case)
        c = dict(case)
        c["frames"] = [{"step": fr["step"], "state": f32[fr["step"]]} for fr in case["frames"]]
        c["agents"], c["mean"] = agents, mean
        out_cases.append(c)
    return out_cases


def main():
    torch.set_num_threads(1)
    compare("tiny.json", OUT)
    cases = compare("kit_numpy.json", os.path.join(FIXTURES, "kit"))
    note = f"written by tools/crosscheck_torch.py with torch {torch.__version__} on CPU, float32; frames are [rows][cols][channels]"
    with open(os.path.join(OUT, "kit_torch.json"), "w") as f:
        json.dump({"note": note, "cases": cases}, f)
    print("wrote", os.path.join(OUT, "kit_torch.json"))


if __name__ == "__main__":
    main()

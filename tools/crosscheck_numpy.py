#!/usr/bin/env python3
"""Independent NumPy implementation of the NCA forward pass, written as PyTorch computes it,
to produce the cross-check fixtures the Rust tests hold ncasense against.

Nothing here comes from the Rust code. The forward pass is the reference kit's module

    nn.Sequential(Conv2d(C, 3C, 3, padding=1, groups=C, bias=False),   # update.0 (fixed)
                  Conv2d(3C, H, 1), ReLU(), Conv2d(H, U, 1))            # update.1, update.3

applied to a state tensor [C, rows, cols]: conv2d is cross-correlation (no kernel flip) with zero
padding; a grouped conv with groups=C gives input channel c to out channels 3c, 3c+1, 3c+2; the
residual is added to the estimate channels (outputs 0..2) and the hidden channels (outputs 2..),
at cells where the fixed fire mask is true (and, for the relative variant, the sensor reading is
> 0). The convolutions are explicit loops over np.pad'ed arrays; the sums run in float64.

Writes (paths relative to the repository root):
  crates/ncasense/tests/fixtures/crosscheck/tiny_*.safetensors  tiny models from a seeded RNG,
      written with a hand-made safetensors header (no torch, no safetensors package)
  crates/ncasense/tests/fixtures/crosscheck/tiny.json  their inputs, fire masks and every frame
  crates/ncasense/tests/fixtures/crosscheck/kit_numpy.json  the kit's models (copied into
      crates/ncasense/tests/fixtures/kit/) on fixed inputs

Run: python3 tools/crosscheck_numpy.py   (needs numpy only)
"""

import json
import os
import struct

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIXTURES = os.path.join(ROOT, "crates", "ncasense", "tests", "fixtures")
OUT = os.path.join(FIXTURES, "crosscheck")
KIT = os.path.join(FIXTURES, "kit")

SOBEL_X = np.outer([1.0, 2.0, 1.0], [-1.0, 0.0, 1.0]) / 8.0  # rows grow downward
SOBEL_Y = SOBEL_X.T
IDENTITY = np.zeros((3, 3))
IDENTITY[1, 1] = 1.0
MASKS = {
    "chebyshev": np.ones((3, 3)),
    "manhattan": np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 1.0], [0.0, 1.0, 0.0]]),
}


def bank(channels, neighbourhood):
    """update.0.weight [3C, 1, 3, 3]: out channel 3c+f is filter f on channel c."""
    m = MASKS[neighbourhood]
    w = np.zeros((3 * channels, 1, 3, 3))
    for c in range(channels):
        for f, k in enumerate((IDENTITY, SOBEL_X, SOBEL_Y)):
            w[3 * c + f, 0] = k * m
    return w


# ---- safetensors by hand -------------------------------------------------------------------


def write_safetensors(path, tensors, metadata=None):
    """tensors: dict name -> float array (stored F32 little-endian)."""
    header = {}
    if metadata is not None:
        header["__metadata__"] = metadata
    blobs, offset = [], 0
    for name in sorted(tensors):
        data = np.ascontiguousarray(tensors[name], dtype="<f4").tobytes()
        header[name] = {"dtype": "F32", "shape": list(tensors[name].shape), "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":"), sort_keys=True).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for b in blobs:
            f.write(b)


def read_safetensors(path):
    raw = open(path, "rb").read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    data = raw[8 + n :]
    out = {}
    for name, info in header.items():
        assert info["dtype"] == "F32", (name, info["dtype"])
        s, e = info["data_offsets"]
        out[name] = np.frombuffer(data[s:e], dtype="<f4").reshape(info["shape"]).astype(np.float64)
    return out, meta


# ---- the forward pass, as PyTorch computes it ----------------------------------------------


def conv2d_grouped_3x3(x, w):
    """F.conv2d(x, w, padding=1, groups=C) for x [C, R, K], w [3C, 1, 3, 3]."""
    channels, rows, cols = x.shape
    per_group = w.shape[0] // channels
    xp = np.pad(x, ((0, 0), (1, 1), (1, 1)))  # zeros beyond the edge
    y = np.zeros((w.shape[0], rows, cols))
    for o in range(w.shape[0]):
        c = o // per_group
        for i in range(rows):
            for j in range(cols):
                y[o, i, j] = np.sum(w[o, 0] * xp[c, i : i + 3, j : j + 3])  # cross-correlation
    return y


def conv2d_1x1(x, w, b):
    """F.conv2d(x, w, b) for a 1x1 kernel: x [I, R, K], w [O, I, 1, 1]."""
    out = np.zeros((w.shape[0],) + x.shape[1:])
    for o in range(w.shape[0]):
        out[o] = b[o] + np.tensordot(w[o, :, 0, 0], x, axes=(0, 0))
    return out


def step(x, t, layout, variant, fire):
    e, k, s, h = layout
    y = conv2d_grouped_3x3(x, t["update.0.weight"])
    hid = np.maximum(conv2d_1x1(y, t["update.1.weight"], t["update.1.bias"]), 0.0)
    dx = conv2d_1x1(hid, t["update.3.weight"], t["update.3.bias"])
    mask = fire.astype(np.float64)
    if variant == "relative":
        mask = mask * (x[e + k] > 0)
    new = x.copy()
    new[0:e] += dx[0:e] * mask
    new[e + k + s :] += dx[e:] * mask
    return new


def initial_state(layout, variant, pitch, reading):
    e, k, s, h = layout
    rows, cols = reading.shape
    x = np.zeros((e + k + s + h, rows, cols))
    for i in range(rows):
        for j in range(cols):
            px = -cols * pitch / 2 + (j + 0.5) * pitch
            py = -rows * pitch / 2 + (i + 0.5) * pitch
            if variant == "absolute":
                x[0:2, i, j] = (px, py)
                if k:
                    x[e : e + 2, i, j] = (px, py)
    x[e + k] = reading
    return x


def run(t, layout, variant, pitch, reading, fires):
    x = initial_state(layout, variant, pitch, reading)
    frames = []
    for fire in fires:
        x = step(x, t, layout, variant, fire)
        frames.append(x)
    return frames


def estimate(x, layout, variant, pitch):
    e, k, s, h = layout
    _, rows, cols = x.shape
    agents, chosen = [], []
    for i in range(rows):
        for j in range(cols):
            a = [x[0, i, j], x[1, i, j]]
            if variant == "relative":
                a[0] += -cols * pitch / 2 + (j + 0.5) * pitch
                a[1] += -rows * pitch / 2 + (i + 0.5) * pitch
            agents.append(a)
            if variant == "absolute" or x[e + k, i, j] > 0:
                chosen.append(a)
    mean = np.mean(chosen, axis=0).tolist() if chosen else None
    return agents, mean


def cells(x):
    """[C, R, K] -> flat [R][K][C] (ncasense's row-major cell order)."""
    return np.transpose(x, (1, 2, 0)).reshape(-1).tolist()


def case(name, model_file, t, layout, variant, neighbourhood, pitch, reading, fires, keep=None):
    """keep: the 1-based steps whose frames go into the fixture (default: all)."""
    frames = run(t, layout, variant, pitch, reading, fires)
    keep = keep or range(1, len(fires) + 1)
    agents, mean = estimate(frames[-1], layout, variant, pitch)
    return {
        "name": name,
        "model": model_file,
        "layout": list(layout),
        "variant": variant,
        "neighbourhood": neighbourhood,
        "pitch": pitch,
        "rows": reading.shape[0],
        "cols": reading.shape[1],
        "reading": reading.reshape(-1).tolist(),
        "steps": len(fires),
        "fires": [f.astype(int).reshape(-1).tolist() for f in fires],
        "frames": [{"step": k, "state": cells(frames[k - 1])} for k in keep],
        "agents": agents,
        "mean": mean,
    }


# ---- fixtures ------------------------------------------------------------------------------


def tiny_models(rng):
    hidden_units = 8
    cases = []
    for variant, layout, pitch in (("absolute", (2, 2, 1, 10), 37.5), ("relative", (2, 0, 1, 10), 1.0)):
        channels, uw = sum(layout), layout[0] + layout[3]
        for neighbourhood in ("chebyshev", "manhattan"):
            t = {
                "update.0.weight": bank(channels, neighbourhood),
                "update.1.weight": rng.uniform(-0.3, 0.3, (hidden_units, 3 * channels, 1, 1)),
                "update.1.bias": rng.uniform(-0.3, 0.3, hidden_units),
                "update.3.weight": rng.uniform(-0.3, 0.3, (uw, hidden_units, 1, 1)),
                "update.3.bias": rng.uniform(-0.3, 0.3, uw),
            }
            t = {k: v.astype(np.float32).astype(np.float64) for k, v in t.items()}  # the stored values
            file = f"tiny_{variant}_{neighbourhood}.safetensors"
            if variant == "absolute" and neighbourhood == "chebyshev":
                meta = None  # as torch's save_file(state_dict()) writes it: the layout is inferred
            else:
                meta = {
                    "format": "ncasense-nca",
                    "format_version": "1",
                    "estimate_channels": str(layout[0]),
                    "constant_channels": str(layout[1]),
                    "sensor_channels": str(layout[2]),
                    "hidden_channels": str(layout[3]),
                    "variant": variant,
                    "neighbourhood": neighbourhood,
                    "hidden_units": str(hidden_units),
                    "fire_rate": "0.8",
                    "steps_min": "15",
                    "steps_max": "30",
                    "pitch": str(pitch),
                }
            write_safetensors(os.path.join(OUT, file), t, meta)
            for rows, cols in ((4, 4), (3, 5)):
                if variant == "absolute":
                    reading = rng.uniform(0.0, 3.0, (rows, cols)) * (rng.uniform(size=(rows, cols)) < 0.7)
                else:
                    reading = (rng.uniform(size=(rows, cols)) < 0.5).astype(np.float64)
                reading = reading.astype(np.float32).astype(np.float64)
                fires = [rng.uniform(size=(rows, cols)) < 0.7 for _ in range(4)]
                name = f"{variant}-{neighbourhood}-{rows}x{cols}"
                cases.append(case(name, file, t, layout, variant, neighbourhood, pitch, reading, fires))
    return cases


def blob(rows, cols, pitch, centre, scale, spread):
    """A smooth load footprint: what a pressed object gives, for a plausible kit input."""
    r = np.zeros((rows, cols))
    for i in range(rows):
        for j in range(cols):
            px = -cols * pitch / 2 + (j + 0.5) * pitch
            py = -rows * pitch / 2 + (i + 0.5) * pitch
            r[i, j] = scale * np.exp(-((px - centre[0]) ** 2 + (py - centre[1]) ** 2) / (2 * spread**2))
    return np.round(r, 2).astype(np.float32).astype(np.float64)


KEEP = (1, 5, 20)  # frames kept for the kit's 20-step runs (the fixture stays small)


def kit_cases(rng):
    cases = []
    for file in ("Calibrated.safetensors", "Uncalibrated.safetensors"):
        t, meta = read_safetensors(os.path.join(KIT, file))
        layout = tuple(int(meta[k]) for k in ("estimation_dim", "constant_dim", "sensor_dim", "hidden_dim"))
        reading = blob(4, 4, 37.5, (12.0, -20.0), 180.0, 30.0)
        all_fire = [np.ones((4, 4), bool)] * 20
        cases.append(case(f"{file}-all-fire", file, t, layout, "absolute", "chebyshev", 37.5, reading, all_fire, KEEP))
        masked = [rng.uniform(size=(4, 4)) < 0.8 for _ in range(20)]
        cases.append(case(f"{file}-masked", file, t, layout, "absolute", "chebyshev", 37.5, reading, masked, KEEP))
    file = "Scalability.safetensors"
    t, meta = read_safetensors(os.path.join(KIT, file))
    layout = tuple(int(meta[k]) for k in ("estimation_dim", "constant_dim", "sensor_dim", "hidden_dim"))
    # A T tetromino on an 8x8 board, and an S on a 6x10 board (binary contact).
    t_shape = np.zeros((8, 8))
    t_shape[2, 2:5] = 1.0
    t_shape[3, 3] = 1.0
    s_shape = np.zeros((6, 10))
    s_shape[3, 5:7] = 1.0
    s_shape[4, 4:6] = 1.0
    for name, reading in (("T-8x8", t_shape), ("S-6x10", s_shape)):
        rows, cols = reading.shape
        fires = [np.ones((rows, cols), bool)] * 20
        cases.append(case(f"{file}-{name}", file, t, layout, "relative", "chebyshev", 1.0, reading, fires, KEEP))
    masked = [rng.uniform(size=(8, 8)) < 0.8 for _ in range(20)]
    cases.append(case(f"{file}-T-8x8-masked", file, t, layout, "relative", "chebyshev", 1.0, t_shape, masked, KEEP))
    return cases


def main():
    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(20240607)
    note = "written by tools/crosscheck_numpy.py (float64 NumPy, PyTorch conv semantics); frames are [rows][cols][channels]"
    with open(os.path.join(OUT, "tiny.json"), "w") as f:
        json.dump({"note": note, "cases": tiny_models(rng)}, f)
    with open(os.path.join(OUT, "kit_numpy.json"), "w") as f:
        json.dump({"note": note, "cases": kit_cases(rng)}, f)
    print("wrote", OUT)


if __name__ == "__main__":
    main()

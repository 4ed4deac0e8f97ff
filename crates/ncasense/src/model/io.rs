//! Weight files: safetensors with the PyTorch `nn.Sequential` names of SPEC §6 (being built).

"""ONNX export of the learned models with their warps: the learned-perception milestone."""

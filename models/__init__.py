"""Learned perception models (warp-fronted CNNs and heads): the learned-perception milestone."""

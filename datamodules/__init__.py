"""Lightning DataModules over the generated shards: the learned-perception milestone."""

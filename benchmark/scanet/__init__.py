"""SCANet, the paper's learned corrector: config, model, data, loss, policy, training and the
benchmark plug-in (docs/SCANET.md). Every module but `config` and `policy` imports torch."""

"""SCANet, the paper's learned corrector: config, model, data, loss, policy, training and the
benchmark plug-ins (docs/models/scanet.md). `config`, `lattice`, `seats`, `policy`, `shipped`,
`options` and `plugin` (the corrector's and trainer's declarations) do not import torch; the
others do. It imports only the public surface of `legoeca` and `benchmark`
(docs/reference/public-api.md) and is registered by entry point, as a third party's model is."""

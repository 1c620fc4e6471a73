"""SCANet, the paper's learned corrector: config, model, data, loss, policy, training and the
benchmark plug-ins (docs/models/scanet.md). `config`, `lattice`, `seats`, `policy`, `shipped` and
`plugin` (the corrector's and trainer's declarations) do not import torch; the others do."""

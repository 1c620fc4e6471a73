"""render-rank: a learned corrector that ranks render-and-compare candidates with a model
trained on LEGO-ECA (docs/models/render-rank.md). Importing this package imports no model
library; the corrector and the trainer import LightGBM when they run."""

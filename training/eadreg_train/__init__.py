"""eadreg training package: PyTorch training and export of the networks that include/eadreg/nn runs."""

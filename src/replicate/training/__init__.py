"""The parts of training (:mod:`replicate.train`, paper Sec. IV-C):
:mod:`~replicate.training.config` (the configuration, the device and number format),
:mod:`~replicate.training.batches` (the data, batch by batch), :mod:`~replicate.training.loss`
(eq. 11 and the validation metrics) and :mod:`~replicate.training.distributed` (torchrun)."""

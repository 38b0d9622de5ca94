"""Reference models of the benchmark: constant velocity, the Shifts CNN, the Shifts-winning ViT-transformer.

Modules (importing this package imports none of them, nor torch):

- :mod:`baselines.registry`: ``BASELINES``, ``get_baseline(name) -> BaselineSpec`` (config class,
  presets, factory).
- :mod:`baselines.prediction`: ``Prediction`` (trajectories (B, K, 25, 2), weights (B, K), uncertainty (B,))
  and the ``Predictor`` protocol that makes one per batch.
- :mod:`baselines.constant_velocity`, :mod:`baselines.cnn`, :mod:`baselines.vit_transformer`: the models.
- :mod:`baselines.losses`: the mixture cNLL and the uncertainty RMSE; :mod:`baselines.rip`: ensembles.
- :mod:`baselines.train`: ``TrainConfig`` and ``train`` (resumable, DDP under torchrun);
  :mod:`baselines.checkpoint`: checkpoint files.
- :mod:`baselines.predict`: ``ModelPredictor``, ``predict_dataset`` (a split -> a validated Submission),
  ``score_split`` (through ``benchmark.evaluate``).
- :mod:`baselines.run`: ``run_baseline``, ``train_baseline``, ``predict_checkpoint``, ``load_trained``:
  what ``bench run-baseline``, ``bench train-baseline`` and ``bench predict`` call.
"""

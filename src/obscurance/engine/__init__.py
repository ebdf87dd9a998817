"""Where windows are planned and computed: :mod:`~obscurance.engine.tiling` (window arithmetic),
:mod:`~obscurance.engine.pipeline` (the plan, the one writer), :mod:`~obscurance.engine.workers`
(worker threads or dask), :mod:`~obscurance.engine.signals`, :mod:`~obscurance.engine.allocator`.
"""

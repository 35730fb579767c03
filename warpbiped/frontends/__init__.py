"""The front-ends of a :class:`~warpbiped.env.BipedEnv` run, all reading it through
:mod:`warpbiped.env.snapshot`: :mod:`~warpbiped.frontends.evaluate` (``warpbiped eval``: metrics and plots),
:mod:`~warpbiped.frontends.video` (GIF / MP4), :mod:`~warpbiped.frontends.usd_export` (USD files) and
:mod:`~warpbiped.frontends.play` (``warpbiped play``: a live Newton viewer)."""

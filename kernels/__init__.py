"""Warp kernels of warpbiped (kernels and ``wp.func`` only; launch code lives in :mod:`warpbiped`)."""

"""The controller on a board: standalone C (``embedded``), the sampled hardware loop with
sensor models (``hardware``, its driver in ``c/``), and the slowest sample rate that
still holds (``sample_rate``).
"""

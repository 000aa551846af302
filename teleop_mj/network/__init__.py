"""Two sites joined by a network: the channel (delay, jitter, loss), wave variables, time-domain passivity.

No MuJoCo here: these blocks see numbers, never MjData.
"""

"""Tables, statistics and figures of finished runs (pandas frames in, numbers and PNGs out)."""

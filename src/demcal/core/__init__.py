"""The leaf of demcal: plain data types and file IO (run spec and key, failure, run result, curve,
atomic writes). It imports nothing of demcal; everything else may import it."""

"""Numerics below the model: matrix-vector products whose rows do not depend on the batch,
and exact rational linear algebra."""

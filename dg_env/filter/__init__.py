"""The Kalman filter: its update on each covariance path, the covariance recursion, filterpy's
oracle."""

"""File formats: MCAP recordings, the dataset manifest, features tables, torque series,
real recordings of other formats, and channel export."""

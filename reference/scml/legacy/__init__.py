"""Legacy SCML formats: read and write PTM (and, later, RTI and Relight)."""

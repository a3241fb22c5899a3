"""RailContact: a rail that carries the wheel contact (and, by contract, the wheels and primary suspension)."""

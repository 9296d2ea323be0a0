"""``python -m sim_bridge.cartpole_node``: the cart-pole behind the ``sim_bridge`` node (``robot_io.CARTPOLE``)."""
from sim_bridge.node import cartpole_main as main

if __name__ == "__main__":
    raise SystemExit(main())

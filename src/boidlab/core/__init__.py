"""World state, geometry, actions and leader paths: everything the physics needs."""

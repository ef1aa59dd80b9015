name: exact  # FCL on the meshes

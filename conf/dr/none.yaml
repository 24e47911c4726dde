# No domain randomisation: the box keeps the scene's nominal friction (0.5) and mass (0.3 kg).
enabled: false
friction: [0.5, 0.5]
mass: [0.3, 0.3]

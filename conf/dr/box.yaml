# Domain randomisation of the pushed box during training (push only), uniform per episode.
enabled: true
friction: [0.3, 0.7]    # sliding friction coefficient
mass: [0.2, 0.5]        # kg

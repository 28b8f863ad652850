"""Clear Sailing's battle effects: splashes, keel spray, smoke and debris (issue 18).

The talk (NVIDIA, 2004) draws a cannonball's splash with many water-droplet sprites, spray
rising between the ribs where the hull plunges into the sea, smoke as large animated
sprites along the firing line that slow quickly, rise slowly, fade and are darker
underneath, and debris as many small tumbling triangles.  Here:

* :mod:`~mi_gems.fx.motion` -- the one motion model of every particle (linear drag toward
  an ambient velocity plus a constant acceleration, integrated exactly; spin with drag);
* :mod:`~mi_gems.fx.pool` -- fixed-capacity particle storage: emit, step, kill, capped
  counts with a warning (no Python loop over particles);
* :mod:`~mi_gems.fx.laws` -- the closed forms: splash height against impact speed (crater
  energy balance), apex heights with drag, smoke growth and fade, cannonball aim;
* :mod:`~mi_gems.fx.emitters` -- splash, keel spray, smoke burst and debris burst;
* :mod:`~mi_gems.fx.sprites` -- camera-facing quads and tumbling triangles as one mesh
  each, and the sprite patterns (droplets, smoke) of the ``sprite`` texture;
* :mod:`~mi_gems.fx.volume` -- the smoke as a heterogeneous volume (the reference);
* :mod:`~mi_gems.fx.composite` -- the sprite pass: sprites lit once per particle and
  alpha-blended over the path-traced frame (the talk's way of drawing them);
* :mod:`~mi_gems.fx.track` -- the ``battle`` and ``keel_spray`` kinds of ``*.anim.json``.

Plugins: the ``particles`` shape, the ``sprite`` texture and the ``spritepass`` integrator.
"""

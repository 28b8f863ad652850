<scene version="3.0.0">
    <!-- Clear Sailing's battle (NVIDIA 2004; issue 18): the rigged ship of clear_sailing.xml
         under way on the same Gerstner sea, a cannon on its port side firing (smoke along
         the firing line), an enemy ball striking the sea beside it (a splash of droplet
         sprites) and one striking its hull (tumbling splinters and a puff of dust), keel
         spray where the hull plunges into the waves.  The sea, sky, ship, sails and
         rigging blocks are copied from clear_sailing.xml (owned by the sea and ship
         engineers; keep them in step).  The effects are `particles` meshes driven by the
         `battle` and `keel_spray` kinds of clear_sailing_battle.anim.json (mi_gems.fx):
             mi-gems animate scenes_xml/clear_sailing_battle.xml (the README gives the options)
         A single render shows the scene as loaded (no particles, the balls hidden).
         Sprites are `mask` BSDFs, blended by the `spritepass` integrator below; with
         -D sprites=false volpath (not path) path-traces them, passing through their
         transparent part without spending a bounce. -->
    <default name="spp" value="64"/>
    <default name="width" value="320"/>
    <default name="height" value="180"/>
    <default name="time" value="12.5"/>
    <default name="resolution" value="150"/>
    <default name="tessellation" value="projected"/>
    <default name="waves_file" value="data/clear_sailing_waves.csv"/>
    <default name="fresnel" value="schlick"/>
    <default name="exponent" value="5"/>
    <default name="upwelling" value="0.017, 0.10, 0.25"/>
    <default name="glossy_weight" value="0.2"/>
    <default name="sun_scale" value="1"/>
    <default name="max_depth" value="8"/>
    <default name="smoke_underside" value="0.55"/>
    <default name="smoke_octaves" value="4"/>
    <default name="sprite_g" value="0.6"/>
    <default name="sprites" value="true"/>

    <!-- the sprites (splash, spray, smoke) are drawn as in the talk: lit once per particle
         and alpha-blended over the frame (`spritepass`, mi_gems.fx.composite); the nested
         integrators below render everything else.  -D sprites=false path-traces the sprites as `mask`
         surfaces instead (slow and grainy: every path and shadow ray crosses them).
         Four octaves of multiple scattering with the darker underside: the pair that came
         closest to the smoke as a path-traced volume (the fx_smoke validation case);
         forward scattering g = 0.6 (fx_smoke_backlit).  The blend takes 16 camera rays per
         pixel (antialiasing only: it has no noise of its own); the sea, sky and ship take
         the scene's 64 (their sky light is noisy below that). -->
    <integrator type="spritepass">
        <boolean name="enabled" value="$sprites"/>
        <integer name="octaves" value="$smoke_octaves"/>
        <float name="g" value="$sprite_g"/>
        <integer name="light_samples" value="64"/>
        <integer name="spp" value="16"/>
        <!-- the ship in the talk's four lights (sun with a depth-map shadow, sky, ambient,
             the sea's light: `shiplight`); the sea and the sky path-traced.  A path-traced
             ship shows the sun's glints off the sea on its sails as fireflies at 64 spp. -->
        <integrator type="shiplight">
            <integrator type="volpath">
                <integer name="max_depth" value="$max_depth"/>
            </integrator>
        </integrator>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="55"/>
        <float name="near_clip" value="0.05"/>
        <float name="far_clip" value="100000"/>
        <transform name="to_world">
            <lookat origin="-16, 34, 4" target="6, 70, 5" up="0, 0, 1"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
            <string name="pixel_format" value="rgb"/>
        </film>
    </sensor>

    <!-- sky and sun (sunsky: sky model with the sun disk, zenith = +z); the sun stands
         ~25 deg above the horizon ahead of the camera.  -D sun_scale=0 leaves the sky. -->
    <emitter type="sunsky" id="sky">
        <vector name="sun_direction" x="-0.30" y="0.85" z="0.42"/>
        <float name="turbidity" value="3"/>
        <float name="sun_scale" value="$sun_scale"/>
    </emitter>

    <shape type="gerstner" id="ocean">
        <string name="waves_file" value="$waves_file"/>
        <float name="time" value="$time"/>
        <integer name="resolution" value="$resolution"/>
        <string name="tessellation" value="$tessellation"/>
        <float name="size" value="400"/>
        <float name="max_distance" value="20000"/>
        <float name="bound_sigmas" value="4"/>
        <ref id="camera" name="sensor"/>
        <bsdf type="ocean_water" id="water">
            <string name="fresnel" value="$fresnel"/>
            <float name="exponent" value="$exponent"/>
            <rgb name="upwelling" value="$upwelling"/>
            <float name="glossy_weight" value="$glossy_weight"/>
            <float name="shininess" value="800"/>
        </bsdf>
    </shape>

    <!-- the ship (mi_gems.ship; `mi-gems ship build` writes its files): a lofted hull with
         keel, deck, bulwarks and gun ports (closed: the boat simulation clips it against the
         waves), masts, yards and bowsprit, painted through vertex colours.  Local frame:
         keel bottom at midship at the origin, x starboard, y forward (bow), z up; the
         design waterline is z = 2.6, so z = -2.6 floats it on the mean sea level. -->
    <shape type="shapegroup" id="ship_geometry">
        <shape type="ply" id="ship_hull">
            <string name="filename" value="data/ship_hull.ply"/>
            <bsdf type="diffuse">
                <texture type="mesh_attribute" name="reflectance"><string name="name" value="vertex_color"/></texture>
            </bsdf>
        </shape>
        <shape type="ply" id="ship_spars">
            <string name="filename" value="data/ship_spars.ply"/>
            <bsdf type="diffuse">
                <texture type="mesh_attribute" name="reflectance"><string name="name" value="vertex_color"/></texture>
            </bsdf>
        </shape>
        <shape type="ply" id="ship_fittings">
            <string name="filename" value="data/ship_fittings.ply"/>
            <bsdf type="diffuse">
                <texture type="mesh_attribute" name="reflectance"><string name="name" value="vertex_color"/></texture>
            </bsdf>
        </shape>
    </shape>
    <shape type="instance" id="ship">
        <ref id="ship_geometry"/>
        <transform name="to_world">
            <rotate z="1" angle="37"/>
            <translate x="12" y="70" z="-2.6"/>
        </transform>
    </shape>
    <!-- sails (two-sided canvas, `sail`) and rigging (shrouds, stays, ratlines, lifts,
         braces), in world space at the ship's placement; the ropes are phone wires
         (`phonewire`: at least one pixel wide, opacity true / clamped radius, re-clamped
         when the camera moves); the ship_rig track of the .anim.json moves them with the
         ship, sways the running rigging and fills the sails as cloth -->
    <shape type="ply" id="ship_sails">
        <string name="filename" value="data/ship_sails.ply"/>
        <transform name="to_world">
            <rotate z="1" angle="37"/>
            <translate x="12" y="70" z="-2.6"/>
        </transform>
        <bsdf type="sail"/>
    </shape>
    <shape type="linearcurve" id="ship_rigging_standing">
        <string name="filename" value="data/ship_rigging_standing.txt"/>
        <transform name="to_world">
            <rotate z="1" angle="37"/>
            <translate x="12" y="70" z="-2.6"/>
        </transform>
        <bsdf type="phonewire">
            <float name="radius" value="0.035"/>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.025, 0.02"/></bsdf>
        </bsdf>
    </shape>
    <shape type="linearcurve" id="ship_rigging_ratlines">
        <string name="filename" value="data/ship_rigging_ratlines.txt"/>
        <transform name="to_world">
            <rotate z="1" angle="37"/>
            <translate x="12" y="70" z="-2.6"/>
        </transform>
        <bsdf type="phonewire">
            <float name="radius" value="0.012"/>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.05, 0.04, 0.03"/></bsdf>
        </bsdf>
    </shape>
    <shape type="linearcurve" id="ship_rigging_running">
        <string name="filename" value="data/ship_rigging_running.txt"/>
        <transform name="to_world">
            <rotate z="1" angle="37"/>
            <translate x="12" y="70" z="-2.6"/>
        </transform>
        <bsdf type="phonewire">
            <float name="radius" value="0.018"/>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.20, 0.16, 0.10"/></bsdf>
        </bsdf>
    </shape>

    <!-- ===== battle effects (mi_gems.fx) ===== -->
    <!-- splash droplets: camera-facing sprites of drop clusters, backlit spray glows
         through the two-sided canvas-like `sail` BSDF (diffuse reflection + transmission) -->
    <shape type="particles" id="fx_droplets">
        <integer name="capacity" value="6000"/>
        <boolean name="rotate" value="true"/>
        <ref id="camera" name="sensor"/>
        <bsdf type="mask">
            <texture type="sprite" name="opacity">
                <string name="pattern" value="droplets"/>
                <integer name="frames" value="8"/>
            </texture>
            <bsdf type="sail">
                <rgb name="reflectance" value="0.62, 0.66, 0.68"/>
                <rgb name="transmittance" value="0.30, 0.31, 0.31"/>
            </bsdf>
        </bsdf>
    </shape>
    <shape type="particles" id="fx_spray">
        <integer name="capacity" value="4000"/>
        <boolean name="rotate" value="true"/>
        <ref id="camera" name="sensor"/>
        <bsdf type="mask">
            <texture type="sprite" name="opacity">
                <string name="pattern" value="droplets"/>
                <integer name="frames" value="8"/>
                <integer name="seed" value="3"/>
            </texture>
            <bsdf type="sail">
                <rgb name="reflectance" value="0.62, 0.66, 0.68"/>
                <rgb name="transmittance" value="0.30, 0.31, 0.31"/>
            </bsdf>
        </bsdf>
    </shape>
    <!-- powder smoke: large animated sprites (the talk's 3-D texture), their underside
         darker as if lit from above (-D smoke_underside=0 switches the trick off) -->
    <shape type="particles" id="fx_smoke">
        <integer name="capacity" value="600"/>
        <ref id="camera" name="sensor"/>
        <bsdf type="mask">
            <texture type="sprite" name="opacity">
                <string name="pattern" value="smoke"/>
            </texture>
            <!-- the talk's darker underside: a blend toward black by the sprite's height -->
            <bsdf type="blendbsdf">
                <texture type="sprite" name="weight">
                    <string name="output" value="shade"/>
                    <float name="underside" value="$smoke_underside"/>
                </texture>
                <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>
                <bsdf type="sail">
                    <rgb name="reflectance" value="0.60, 0.60, 0.58"/>
                    <rgb name="transmittance" value="0.30, 0.30, 0.29"/>
                </bsdf>
            </bsdf>
        </bsdf>
    </shape>
    <!-- debris: one tumbling splinter per particle, coloured like the hull's planking -->
    <shape type="particles" id="fx_debris">
        <string name="kind" value="triangles"/>
        <integer name="capacity" value="400"/>
        <bsdf type="twosided">
            <bsdf type="diffuse">
                <texture type="mesh_attribute" name="reflectance"><string name="name" value="vertex_color"/></texture>
            </bsdf>
        </bsdf>
    </shape>
    <!-- the cannonballs (moved along their flights; hidden under the sea otherwise) -->
    <shape type="sphere" id="ball_ours">
        <transform name="to_world"><scale value="0.001"/><translate x="12" y="70" z="-60"/></transform>
        <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.02, 0.02, 0.02"/><float name="alpha" value="0.3"/></bsdf>
    </shape>
    <shape type="sphere" id="ball_sea">
        <transform name="to_world"><scale value="0.001"/><translate x="12" y="70" z="-60"/></transform>
        <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.02, 0.02, 0.02"/><float name="alpha" value="0.3"/></bsdf>
    </shape>
    <shape type="sphere" id="ball_hull">
        <transform name="to_world"><scale value="0.001"/><translate x="12" y="70" z="-60"/></transform>
        <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.02, 0.02, 0.02"/><float name="alpha" value="0.3"/></bsdf>
    </shape>
</scene>

<scene version="3.0.0">
    <!-- Clear Sailing (NVIDIA 2004): the open sea under a 10 m/s wind, a ship, the sun
         about 26 degrees above the horizon ahead of the camera.  The real-time
         approximation: 45 Gerstner waves sampled from a Pierson-Moskowitz spectrum on a
         150x150 grid tessellated in eye space (Johanson's projected grid, anti-aliased:
         waves the far rows cannot carry become shading roughness), shaded with the
         talk's Fresnel blend of sky and sun reflection and a constant up-welling colour
         (ocean_water), Jacobian foam on the crests, and the ship's reflection looked up
         in a 2-D copy of the ship (sky) and its depth map from the sun (sun glitter).
         The path-traced counterpart with the same camera, sky, waves, foam and ship is
         clear_sailing_reference.xml.

         upwelling, exponent: calibrated against the reference's water medium on
         calibration views apart from the views the validation reports on
         (validation/case_ocean.py, the ocean_calibration validation cases).
         World frame: z up, metres.  Switches (-D): fog=false, reflection=traced (path-trace
         the reflections), foam=false, wind_speed, wind_direction, seed, time, tessellation,
         resolution, fresnel, exponent, upwelling, sun_scale=0 (sky only), sun_x/y/z (the
         direction towards the sun), cam_z, target_y.
         mi-gems render scenes_xml/clear_sailing.xml -o clear_sailing.exr -->
    <default name="spp" value="16"/>
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="time" value="12.5"/>
    <default name="wind_speed" value="10"/>
    <default name="wind_direction" value="80"/>
    <default name="seed" value="0"/>
    <default name="resolution" value="150"/>
    <default name="tessellation" value="projected"/>
    <default name="foam" value="true"/>
    <default name="antialias" value="true"/>
    <default name="fresnel" value="schlick"/>
    <default name="exponent" value="5"/>
    <default name="upwelling" value="0.017, 0.10, 0.25"/>
    <default name="reflection" value="realtime"/>
    <default name="occlusion" value="true"/>
    <default name="billboard_resolution" value="128"/>
    <default name="shadow_resolution" value="256"/>
    <default name="sun_scale" value="1"/>
    <default name="sun_x" value="-0.30"/>
    <default name="sun_y" value="0.85"/>
    <default name="sun_z" value="0.42"/>
    <default name="cam_z" value="5"/>
    <default name="target_y" value="40"/>
    <default name="max_depth" value="6"/>
    <default name="fog" value="true"/>

    <!-- marine haze toward the horizon (the postfx fog stage, Hoffman & Preetham 2002, a
         400 m boundary layer, visibility ~20 km); -D fog=false leaves the path tracer's
         image untouched (what the validation compares with the reference) -->
    <integrator type="fog">
        <boolean name="enabled" value="$fog"/>
        <vector name="up" x="0" y="0" z="1"/>
        <float name="height" value="400"/>
        <rgb name="mie" value="2e-4"/>
        <integrator type="path">
            <integer name="max_depth" value="$max_depth"/>
        </integrator>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="60"/>
        <float name="near_clip" value="0.05"/>
        <float name="far_clip" value="100000"/>
        <transform name="to_world">
            <lookat origin="0, -20, $cam_z" target="0, $target_y, 0" up="0, 0, 1"/>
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
         ~26 deg above the horizon ahead of the camera.  -D sun_scale=0 leaves the sky. -->
    <emitter type="sunsky" id="sky">
        <vector name="sun_direction" x="$sun_x" y="$sun_y" z="$sun_z"/>
        <float name="turbidity" value="3"/>
        <float name="sun_scale" value="$sun_scale"/>
    </emitter>

    <!-- ===================== ship: BEGIN (one block; id="ship" must remain) ==============
         The ship is an instance of the shapegroup ship_geometry: mi.traverse exposes
         ship.to_world, which the boat simulation (mi_gems.sim, clear_sailing.anim.json)
         sets every frame.  clear_sailing.xml's sea refers to both (the ship's reflection),
         so the block comes before the sea. -->
    <!-- the ship (mi_gems.ship; `mi-gems ship build` writes its files): a lofted hull with
         keel, deck, bulwarks and gun ports (closed: the boat simulation clips it against the
         waves), masts, yards and bowsprit, painted through vertex colours under a varnish
         (principled, roughness 0.45).  Local frame:
         keel bottom at midship at the origin, x starboard, y forward (bow), z up; the
         design waterline is z = 2.6, so z = -2.6 floats it on the mean sea level. -->
    <shape type="shapegroup" id="ship_geometry">
        <shape type="ply" id="ship_hull">
            <string name="filename" value="data/ship_hull.ply"/>
            <bsdf type="principled">
                <float name="roughness" value="0.45"/>
                <texture type="mesh_attribute" name="base_color"><string name="name" value="vertex_color"/></texture>
            </bsdf>
        </shape>
        <shape type="ply" id="ship_spars">
            <string name="filename" value="data/ship_spars.ply"/>
            <bsdf type="principled">
                <float name="roughness" value="0.45"/>
                <texture type="mesh_attribute" name="base_color"><string name="name" value="vertex_color"/></texture>
            </bsdf>
        </shape>
        <shape type="ply" id="ship_fittings">
            <string name="filename" value="data/ship_fittings.ply"/>
            <bsdf type="principled">
                <float name="roughness" value="0.45"/>
                <texture type="mesh_attribute" name="base_color"><string name="name" value="vertex_color"/></texture>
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
    <!-- ===================== ship: END ===================================================== -->

    <shape type="gerstner" id="ocean">
        <float name="wind_speed" value="$wind_speed"/>
        <float name="wind_direction" value="$wind_direction"/>
        <integer name="seed" value="$seed"/>
        <float name="time" value="$time"/>
        <integer name="resolution" value="$resolution"/>
        <string name="tessellation" value="$tessellation"/>
        <float name="size" value="400"/>
        <float name="max_distance" value="20000"/>
        <float name="bound_sigmas" value="4"/>
        <boolean name="foam" value="$foam"/>
        <boolean name="antialias" value="$antialias"/>
        <ref id="camera" name="sensor"/>
        <bsdf type="ocean_water" id="water">
            <string name="fresnel" value="$fresnel"/>
            <float name="exponent" value="$exponent"/>
            <rgb name="upwelling" value="$upwelling"/>
            <string name="reflection" value="$reflection"/>
            <boolean name="occlusion" value="$occlusion"/>
            <integer name="billboard_resolution" value="$billboard_resolution"/>
            <integer name="shadow_resolution" value="$shadow_resolution"/>
            <ref id="ship" name="occluder"/>
            <ref id="ship_geometry" name="occluder_geometry"/>
            <ref id="ship_sails" name="occluder_sails"/>
            <ref id="sky" name="environment"/>
        </bsdf>
    </shape>
</scene>

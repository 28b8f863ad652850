<scene version="3.0.0">
    <!-- Clear Sailing, path-traced reference: the same camera, sky, waves, foam and ship
         as clear_sailing.xml, but the sea surface is Mitsuba's `roughdielectric` (water,
         eta = 1.333, Beckmann alpha from the gerstner shape's 'vertex_roughness': the
         slopes of the waves the mesh does not carry) over a homogeneous absorbing and
         scattering water medium (sea water: absorption ~(0.45, 0.07, 0.02) /m,
         scattering ~(0.10, 0.12, 0.15) /m, isotropic), under the same foam
         ('vertex_foam', a `blendbsdf` with a white diffuse layer), rendered with volpath.
         The light that enters the water and scatters back out is what ocean_water's
         up-welling term approximates; reflections (the ship's included) are traced.
         -D water_albedo=0 makes the water absorb all light it refracts: the reflection
         alone (the reference of the case ocean_reflection).
         mi-gems render scenes_xml/clear_sailing_reference.xml -D spp=1024 -->
    <default name="spp" value="256"/>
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
    <default name="sun_scale" value="1"/>
    <default name="sun_x" value="-0.30"/>
    <default name="sun_y" value="0.85"/>
    <default name="sun_z" value="0.42"/>
    <default name="cam_z" value="5"/>
    <default name="target_y" value="40"/>
    <default name="max_depth" value="64"/>
    <default name="water_albedo" value="0.18, 0.63, 0.88"/>

    <integrator type="volpath">
        <integer name="max_depth" value="$max_depth"/>
        <integer name="rr_depth" value="16"/>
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
    <!-- sails (two-sided canvas, `sail`) and rigging (true, unclamped rope radii: the
         ground truth of the phone-wire ropes of clear_sailing.xml), in world space at the
         ship's placement -->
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
        <bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.025, 0.02"/></bsdf>
    </shape>
    <shape type="linearcurve" id="ship_rigging_ratlines">
        <string name="filename" value="data/ship_rigging_ratlines.txt"/>
        <transform name="to_world">
            <rotate z="1" angle="37"/>
            <translate x="12" y="70" z="-2.6"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.05, 0.04, 0.03"/></bsdf>
    </shape>
    <shape type="linearcurve" id="ship_rigging_running">
        <string name="filename" value="data/ship_rigging_running.txt"/>
        <transform name="to_world">
            <rotate z="1" angle="37"/>
            <translate x="12" y="70" z="-2.6"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.20, 0.16, 0.10"/></bsdf>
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
        <bsdf type="blendbsdf" id="water">
            <texture type="mesh_attribute" name="weight">
                <string name="name" value="vertex_foam"/>
            </texture>
            <bsdf type="roughdielectric">
                <string name="distribution" value="beckmann"/>
                <float name="int_ior" value="1.333"/>
                <float name="ext_ior" value="1.0"/>
                <texture type="mesh_attribute" name="alpha">
                    <string name="name" value="vertex_roughness"/>
                </texture>
            </bsdf>
            <bsdf type="diffuse">
                <rgb name="reflectance" value="0.8, 0.8, 0.8"/>
            </bsdf>
        </bsdf>
        <medium type="homogeneous" name="interior" id="sea_water">
            <rgb name="sigma_t" value="0.55, 0.19, 0.17"/>
            <rgb name="albedo" value="$water_albedo"/>
            <phase type="isotropic"/>
        </medium>
    </shape>
</scene>

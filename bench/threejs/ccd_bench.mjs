// Benchmark of three.js's CCDIKSolver on the chain and targets of a cases
// file written by the Rust benchmark. Cases format (quaternions [x,y,z,w]):
//   joints         number of rotating joints n
//   iterations     CCD sweeps per solve (ik.iteration)
//   tolerance      "reached" = final effector-target distance <= this
//   reach          sum of bone lengths (optional here)
//   base_position  world position of joint 0
//   base_rotation  world rotation of joint 0's parent frame
//   rest[n]        local rotation of joint i at rest; every solve starts here
//   offsets[n]     joint i -> joint i+1 (last: -> effector), joint i's frame
//   targets[m]     world-space targets
//   solutions[m][n] optional: joint rotations that reach each target (--selftest)
// gen_sample_cases.py writes such a file (sample_cases.json).
//
// Usage: node ccd_bench.mjs CASES.json [--repeat R] [--warmup W] [--detail] [--selftest]
//
//   --repeat R   timed passes over the whole target list (default 20)
//   --warmup W   untimed passes before timing, for the JIT (default: enough
//                passes for 2000 solves, at least 1; on a 6-joint chain
//                the time per solve settles after about 1000-2000 solves,
//                a single pass of 200 targets reads ~15-20% slow)
//   --detail     also report how many CCD sweeps three.js ran and how many
//                it needed to reach the tolerance (untimed; extra fields)
//   --selftest   instead of benchmarking, set the joints to the cases file's
//                optional "solutions" rotations and check the effector lands
//                on each target (validates the forward-kinematics convention)
//
// Prints one line of JSON to stdout.

import { readFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import {
	BufferGeometry,
	Bone,
	Quaternion,
	Skeleton,
	SkinnedMesh,
	Vector3,
	REVISION,
} from 'three';
import { CCDIKSolver } from 'three/examples/jsm/animation/CCDIKSolver.js';

function usage( message ) {

	if ( message ) console.error( message );
	console.error( 'usage: node ccd_bench.mjs CASES.json [--repeat R] [--warmup W] [--detail] [--selftest]' );
	process.exit( 2 );

}

function parseArgs( argv ) {

	const args = { file: null, repeat: 20, warmup: null, selftest: false, detail: false };
	for ( let i = 0; i < argv.length; i ++ ) {

		const a = argv[ i ];
		if ( a === '--repeat' || a === '--warmup' ) {

			const v = Number( argv[ ++ i ] );
			if ( ! Number.isInteger( v ) || v < ( a === '--repeat' ? 1 : 0 ) ) usage( `bad value for ${a}` );
			args[ a.slice( 2 ) ] = v;

		} else if ( a === '--selftest' ) {

			args.selftest = true;

		} else if ( a === '--detail' ) {

			args.detail = true;

		} else if ( a.startsWith( '--' ) ) {

			usage( `unknown option ${a}` );

		} else if ( args.file === null ) {

			args.file = a;

		} else {

			usage( `unexpected argument ${a}` );

		}

	}

	if ( args.file === null ) usage();
	return args;

}

function threeVersion() {

	// three's "exports" map hides ./package.json, so read it next to the
	// resolved entry point (build/three.module.js).
	try {

		const entry = fileURLToPath( import.meta.resolve( 'three' ) );
		const pkg = join( dirname( entry ), '..', 'package.json' );
		return JSON.parse( readFileSync( pkg, 'utf8' ) ).version;

	} catch {

		return `r${REVISION}`;

	}

}

function loadCases( file ) {

	const c = JSON.parse( readFileSync( file, 'utf8' ) );
	const n = c.joints;
	const check = ( cond, what ) => {

		if ( ! cond ) throw new Error( `${file}: ${what}` );

	};

	check( Number.isInteger( n ) && n >= 1, '"joints" must be a positive integer' );
	check( Number.isInteger( c.iterations ) && c.iterations >= 0, '"iterations" must be a non-negative integer' );
	check( typeof c.tolerance === 'number', '"tolerance" must be a number' );
	check( Array.isArray( c.base_position ) && c.base_position.length === 3, '"base_position" must be [x,y,z]' );
	check( Array.isArray( c.base_rotation ) && c.base_rotation.length === 4, '"base_rotation" must be [x,y,z,w]' );
	check( Array.isArray( c.rest ) && c.rest.length === n && c.rest.every( q => q.length === 4 ), `"rest" must hold ${n} quaternions` );
	check( Array.isArray( c.offsets ) && c.offsets.length === n && c.offsets.every( v => v.length === 3 ), `"offsets" must hold ${n} vectors` );
	check( Array.isArray( c.targets ) && c.targets.length >= 1 && c.targets.every( v => v.length === 3 ), '"targets" must be a non-empty list of [x,y,z]' );
	if ( c.solutions !== undefined ) {

		check( Array.isArray( c.solutions ) && c.solutions.length === c.targets.length &&
			c.solutions.every( s => s.length === n && s.every( q => q.length === 4 ) ),
		'"solutions" must hold one list of joints quaternions per target' );

	}

	return c;

}

// Quaternions from the file are normalised: three.js never renormalises a
// bone's quaternion, and Matrix4.compose assumes a unit quaternion.
const quat = ( q ) => new Quaternion( q[ 0 ], q[ 1 ], q[ 2 ], q[ 3 ] ).normalize();
const vec = ( v ) => new Vector3( v[ 0 ], v[ 1 ], v[ 2 ] );

// The rig described in the cases file. Bone order in the skeleton:
// [base, j0 .. j(n-1), effector, target].
function buildRig( c ) {

	const n = c.joints;

	// Not a link: carries the chain's world placement.
	const base = new Bone();
	base.name = 'base';
	base.position.copy( vec( c.base_position ) );
	base.quaternion.copy( quat( c.base_rotation ) );

	const rest = c.rest.map( quat );
	const joints = [];
	let parent = base;
	for ( let i = 0; i < n; i ++ ) {

		const j = new Bone();
		j.name = `j${i}`;
		if ( i > 0 ) j.position.copy( vec( c.offsets[ i - 1 ] ) );
		j.quaternion.copy( rest[ i ] );
		parent.add( j );
		joints.push( j );
		parent = j;

	}

	const effector = new Bone();
	effector.name = 'effector';
	effector.position.copy( vec( c.offsets[ n - 1 ] ) );
	parent.add( effector );

	// Separate, parentless: its local matrix is its world matrix.
	const target = new Bone();
	target.name = 'target';

	const bones = [ base, ...joints, effector, target ];
	const effectorIndex = n + 1;
	const targetIndex = n + 2;

	base.updateMatrixWorld( true );
	target.updateMatrixWorld( true );

	// The solver only uses mesh.skeleton.bones and the bones' matrixWorld; the
	// mesh's own transform is never read (bones are world-space here).
	const mesh = new SkinnedMesh( new BufferGeometry() );
	mesh.bind( new Skeleton( bones ) );

	const ik = {
		target: targetIndex,
		effector: effectorIndex,
		// Effector side first: j(n-1), ..., j0.
		links: joints.map( ( _, i ) => ( { index: i + 1 } ) ).reverse(),
		iteration: c.iterations,
		// Left unset on purpose (the chain is free):
		//   ik.minAngle / ik.maxAngle     (per-step angle clamps; note that
		//                                  minAngle *raises* small steps)
		//   ik.blendFactor                (partial blend with the start pose)
		//   link.limitation               (hinge axis)
		//   link.rotationMin/rotationMax  (Euler clamps)
		//   link.enabled                  (false cuts the chain there)
	};
	const solver = new CCDIKSolver( mesh, [ ik ] );

	// One solve, exactly as timed: pose reset to rest, target placed (its
	// matrixWorld updated: the solver reads target.matrixWorld as is), the
	// chain's world matrices refreshed (the solver reads the links' and the
	// effector's matrixWorld at the start), then solver.update().
	const solve = ( position ) => {

		for ( let i = 0; i < joints.length; i ++ ) joints[ i ].quaternion.copy( rest[ i ] );
		target.position.copy( position );
		target.updateMatrixWorld();
		base.updateMatrixWorld( true );
		solver.update();

	};

	return { base, joints, effector, target, rest, solver, mesh, solve };

}

function main() {

	const args = parseArgs( process.argv.slice( 2 ) );
	const c = loadCases( args.file );
	const rig = buildRig( c );
	const { base, joints, effector } = rig;
	const targets = c.targets.map( vec );
	const n = joints.length;
	const m = targets.length;
	const effectorPos = new Vector3();

	const measureEffector = () => {

		// Recompute every world matrix from the local poses, then read.
		base.updateMatrixWorld( true );
		return effectorPos.setFromMatrixPosition( effector.matrixWorld );

	};

	if ( args.selftest ) {

		if ( c.solutions === undefined ) usage( 'selftest needs a "solutions" field in the cases file' );
		const solutions = c.solutions.map( s => s.map( quat ) );
		let maxFk = 0;
		for ( let t = 0; t < m; t ++ ) {

			for ( let i = 0; i < n; i ++ ) joints[ i ].quaternion.copy( solutions[ t ][ i ] );
			maxFk = Math.max( maxFk, measureEffector().distanceTo( targets[ t ] ) );

		}

		// The solver must leave a consistent pose: its own effector matrixWorld
		// (maintained incrementally by link.updateMatrixWorld(true)) has to agree
		// with a full recomputation from the final quaternions.
		let maxIncremental = 0;
		let maxQuatNormDrift = 0;
		const incremental = new Vector3();
		for ( let t = 0; t < m; t ++ ) {

			rig.solve( targets[ t ] );
			incremental.setFromMatrixPosition( effector.matrixWorld );
			maxIncremental = Math.max( maxIncremental, measureEffector().distanceTo( incremental ) );
			for ( const j of joints ) maxQuatNormDrift = Math.max( maxQuatNormDrift, Math.abs( j.quaternion.length() - 1 ) );

		}

		const ok = maxFk <= 1e-9 * Math.max( 1, c.reach ?? 1 ) && maxIncremental <= 1e-9;
		console.log( JSON.stringify( {
			selftest: ok ? 'pass' : 'FAIL',
			targets: m,
			max_fk_error: maxFk,
			max_incremental_vs_recomputed: maxIncremental,
			max_quat_norm_drift: maxQuatNormDrift,
		} ) );
		process.exit( ok ? 0 : 1 );

	}

	const solve = ( t ) => rig.solve( targets[ t ] );

	// Warm-up (JIT): untimed passes over all targets.
	const warmup = args.warmup ?? Math.max( 1, Math.ceil( 2000 / m ) );
	for ( let w = 0; w < warmup; w ++ ) for ( let t = 0; t < m; t ++ ) solve( t );

	// Timed loop: R passes over the target list; per solve it contains only
	// rig.solve() (reset + set target + matrix updates + solver.update()),
	// no accuracy measurement.
	const start = process.hrtime.bigint();
	for ( let r = 0; r < args.repeat; r ++ ) for ( let t = 0; t < m; t ++ ) solve( t );
	const elapsed = process.hrtime.bigint() - start;
	const nsPerSolve = Number( elapsed ) / ( args.repeat * m );

	// Accuracy: a separate, untimed pass (the solver is deterministic, so this
	// is the result of every timed solve too).
	let reached = 0;
	let sumError = 0;
	let maxError = 0;
	for ( let t = 0; t < m; t ++ ) {

		solve( t );
		const error = measureEffector().distanceTo( targets[ t ] );
		if ( error <= c.tolerance ) reached ++;
		sumError += error;
		maxError = Math.max( maxError, error );

	}

	const detail = args.detail ? sweepDetail( rig, c, targets, measureEffector ) : {};

	console.log( JSON.stringify( {
		solver: 'three.js CCDIKSolver',
		three_version: threeVersion(),
		node: process.version,
		joints: n,
		iterations: c.iterations,
		targets: m,
		ns_per_solve: Math.round( nsPerSolve * 10 ) / 10,
		reached_share: reached / m,
		mean_error: sumError / m,
		max_error: maxError,
		...detail,
	} ) );

}

// Untimed: replays each solve one sweep at a time (ik.iteration = 1, called
// `iterations` times), which gives the same poses as one call with
// ik.iteration = iterations: a sweep depends only on the pose it starts
// from, and CCDIKSolver's only early exit is a sweep that rotates nothing
// (every link's angle < 1e-5 rad), after which further sweeps are no-ops.
function sweepDetail( rig, c, targets, measureEffector ) {

	const { joints, rest, solver, base } = rig;
	const ik = solver.iks[ 0 ];
	const n = joints.length;
	const m = targets.length;
	const before = joints.map( () => new Quaternion() );
	const viaFull = new Vector3();
	let sweepsRun = 0;
	let earlyStops = 0;
	let reachedCount = 0;
	let sweepsToTolerance = 0;
	let maxReplayMismatch = 0;

	for ( let t = 0; t < m; t ++ ) {

		// Reference: the ordinary solve.
		rig.solve( targets[ t ] );
		viaFull.copy( measureEffector() );

		// Replay sweep by sweep.
		for ( let i = 0; i < n; i ++ ) joints[ i ].quaternion.copy( rest[ i ] );
		base.updateMatrixWorld( true );
		ik.iteration = 1;
		let run = 0;
		let stopped = false;
		let toTolerance = measureEffector().distanceTo( targets[ t ] ) <= c.tolerance ? 0 : - 1;
		for ( let k = 0; k < c.iterations; k ++ ) {

			for ( let i = 0; i < n; i ++ ) before[ i ].copy( joints[ i ].quaternion );
			solver.update();
			if ( ! stopped ) run ++;
			const rotated = joints.some( ( j, i ) => ! j.quaternion.equals( before[ i ] ) );
			if ( ! rotated ) stopped = true;
			if ( toTolerance < 0 && measureEffector().distanceTo( targets[ t ] ) <= c.tolerance ) toTolerance = k + 1;

		}

		ik.iteration = c.iterations;
		maxReplayMismatch = Math.max( maxReplayMismatch, measureEffector().distanceTo( viaFull ) );
		sweepsRun += run;
		if ( run < c.iterations ) earlyStops ++;
		if ( toTolerance >= 0 ) {

			reachedCount ++;
			sweepsToTolerance += toTolerance;

		}

	}

	return {
		sweeps_run_mean: sweepsRun / m,
		early_stop_share: earlyStops / m,
		sweeps_to_tolerance_mean: reachedCount > 0 ? sweepsToTolerance / reachedCount : null,
		replay_mismatch: maxReplayMismatch,
	};

}

main();

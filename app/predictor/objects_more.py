"""More everyday object categories for ``objects.py`` (same format as ``objects._TEXT``).

Kept apart so the first table stays readable. Each category lists its usual parts, the usual
material first and plausible alternatives with weights, other names of the part (the last one is
a held-out part name, used by the evaluation only) and a description without material words.
``FAMILIES`` groups related objects: the split draws held-out categories only from families and
every family keeps a member in what the grounding looks up.
"""

TEXT = """
@tools
hacksaw; metal saw, junior hacksaw, bow saw
  blade = steel 6 | saw blade, teeth, cutting edge | the thin toothed strip that cuts
  frame = steel 4, aluminium 2 | bow, body, arch | the bent part that holds the blade taut
  handle = abs plastic 4, wood 2, rubber 1 | grip, hilt, pistol grip | the part you hold
hand plane; wood plane, block plane, jack plane
  body = cast iron 5, steel 2, wood 1 | sole, base, bed | the heavy body that slides on the wood
  blade = steel 6 | iron, cutter, cutting edge | the sharp edge that shaves the wood
  knob = wood 5, abs plastic 1 | handle, front knob, tote | what you push it by
file; metal file, rasp, nail file
  blade = steel 6 | file blade, teeth, cutting face | the rough part that files
  handle = wood 4, abs plastic 3 | grip, tang, hilt | the part you hold
putty knife; scraper, paint scraper, filling knife
  blade = steel 5, stainless steel 2, nylon 1 | scraper blade, edge, flat end | the flat end that scrapes
  handle = abs plastic 4, wood 3 | grip, hilt | the part you hold
spirit level; level, bubble level, carpenter's level
  body = aluminium 5, abs plastic 2, wood 1 | frame, beam, bar | the long straight bar
  vial = acrylic 4, glass 3 | bubble, tube, bubble vial | the small clear tube with the bubble
  liquid = olive oil 3, water 3 | fluid, spirit, contents | what moves inside the tube
soldering iron; solder iron, soldering pen, soldering gun
  tip = copper 4, steel 2 | bit, point, nib | the hot point
  barrel = stainless steel 5 | shaft, tube, heating element | the tube between the tip and the handle
  handle = abs plastic 4, rubber 2 | grip, body, hilt | the part you hold
socket wrench; ratchet, ratchet wrench, socket set
  head = steel 6 | ratchet head, socket, drive | the part that turns the bolt
  handle = steel 5, rubber 1 | grip, shaft, lever | the part you pull
workbench; work bench, work table, carpenter's bench
  top = wood 5, steel 1 | worktop, bench top, surface | the flat top you work on
  legs = wood 4, steel 3 | frame, supports, base | what holds it up
tin snips; metal shears, aviation snips, snips
  blades = steel 6 | jaws, cutters, cutting edges | the parts that cut the sheet
  handles = rubber 3, steel 3, pvc 1 | grips, arms, handle | the parts you squeeze
pickaxe; pick, mattock, pick axe
  head = steel 6, cast iron 1 | pick head, point, blade | the pointed heavy end
  handle = wood 5, carbon fiber 1 | shaft, helve, haft | the long part you swing
@kitchenware
can opener; tin opener, manual can opener, canopener
  cutter = stainless steel 6 | blade, wheel, cutting wheel | the wheel that cuts the lid
  handles = abs plastic 4, stainless steel 3 | arms, grips, handle | the parts you squeeze
garlic press; garlic crusher, garlic squeezer, mincer
  body = stainless steel 4, aluminium 3 | basket, chamber, cup | the holed cup that holds the clove
  handles = stainless steel 4, aluminium 3 | arms, levers, grips | the arms you squeeze
pizza cutter; pizza wheel, rolling cutter, pizza slicer
  wheel = stainless steel 6 | blade, disc, cutter | the round blade that rolls
  handle = abs plastic 4, wood 2, stainless steel 1 | grip, shaft, hilt | the part you hold
measuring cup; measuring jug, measuring beaker, cup measure
  cup = glass 4, abs plastic 3, stainless steel 1 | jug, body, vessel | the marked vessel
  water = water 5, milk 1 | contents, liquid, fill | what is inside it
potato masher; masher, ricer, vegetable masher
  head = stainless steel 6, nylon 1 | plate, grid, masher head | the holed end that crushes
  handle = stainless steel 3, wood 3, abs plastic 2 | grip, shaft, stem | the part you hold
pepper mill; pepper grinder, salt mill, spice grinder
  body = wood 5, acrylic 1, stainless steel 1 | shell, housing, casing | the tall body you twist
  grinder = ceramic 4, steel 3 | burr, mechanism, grinding head | the part that cracks the peppercorns
  peppercorns = rice 5 | pepper, contents, filling | what is inside it
blender; food processor, smoothie maker, liquidiser
  jar = polycarbonate 4, glass 3 | jug, pitcher, container | the clear jug on top
  blades = stainless steel 6 | blade, knives, cutter | the spinning knives at the bottom
  base = abs plastic 5, stainless steel 1 | motor base, body, housing | the heavy part with the motor
  smoothie = milk 3, water 3 | contents, drink, liquid | what is being mixed
toaster; pop-up toaster, electric toaster, bread toaster
  body = stainless steel 4, abs plastic 3 | housing, case, shell | the box with the slots
  lever = abs plastic 5 | handle, button, knob | what you push down
casserole dish; baking dish, gratin dish, roasting dish
  dish = ceramic 4, glass 3, cast iron 2 | body, base, pan | the deep dish
  lid = glass 4, ceramic 3 | cover, top, cap | the top that closes it
  stew = water 3, rice 2 | food, contents, filling | what is cooking in it
oven mitt; oven glove, pot holder, kitchen mitt
  mitt = plush fabric 5, silicone 2 | glove, outer, shell | the padded glove
  lining = foam 4, plush fabric 3 | padding, filling, insulation | the soft inside
slotted spoon; skimmer, strainer spoon, serving spoon
  bowl = stainless steel 5, nylon 2 | head, scoop, spoon head | the holed end
  handle = stainless steel 5, abs plastic 1 | grip, shaft, stem | the long part you hold
cleaver; meat cleaver, butcher knife, chopper
  blade = steel 5, stainless steel 3 | cleaver blade, edge, cutting edge | the broad heavy edge
  handle = wood 4, abs plastic 2 | grip, scales, hilt | the part you hold
@tableware
saucer; tea saucer, small plate, cup plate
  saucer = ceramic 6, glass 1 | dish, plate, base | the small flat dish under a cup
gravy boat; sauce boat, sauceboat, gravy jug
  boat = ceramic 5, stainless steel 2 | body, jug, vessel | the pouring vessel
  gravy = water 3, olive oil 2 | sauce, contents, liquid | what is inside it
butter dish; butter keeper, butter plate, butter tray
  dish = ceramic 5, glass 2 | base, tray, plate | the flat base
  cover = ceramic 4, glass 3 | lid, dome, top | the top over the butter
  butter = butter 6 | block, contents, stick | what is inside it
candlestick; candle holder, candelabra, candle stand
  holder = brass 4, silver 2, glass 1, wood 1 | stand, base, stem | the stand that holds the candle
  candle = wax 6 | taper, candlestick candle, wick | the candle on top
placemat; table mat, place mat, dinner mat
  mat = plush fabric 3, bamboo 2, pvc 2, cork 1 | pad, sheet, surface | the flat mat under the plate
bottle opener; opener, beer opener, church key
  body = stainless steel 5, steel 2 | head, lever, blade | the part that lifts the cap
  handle = wood 3, abs plastic 2, stainless steel 2 | grip, shank, hilt | the part you hold
soup tureen; tureen, serving bowl, soup pot
  tureen = ceramic 6 | body, pot, vessel | the big serving vessel
  soup = water 5 | broth, contents, liquid | what is inside it
@furniture
rocking chair; rocker, porch rocker, nursing chair
  seat = wood 5, plush fabric 1 | sitting surface, chair seat, bottom | the part you sit on
  rockers = wood 6 | runners, curves, base | the curved parts it rocks on
  back = wood 5 | backrest, spindles, back support | the part you lean on
filing cabinet; file cabinet, filing drawers, file drawer
  body = steel 6 | cabinet, carcass, case | the metal box
  drawers = steel 6 | drawer, compartments, files | the boxes that slide out
bean bag; beanbag chair, bean bag chair, sack seat
  cover = plush fabric 4, leather 2, nylon 2 | shell, bag, sack | the bag you sit in
  filling = foam 5, rice 1 | beads, stuffing, contents | the loose filling inside
ottoman; footstool, pouf, hassock
  cushion = foam 5 | top, seat, pad | the padded top
  cover = plush fabric 4, leather 3 | upholstery, covering, fabric | the outer covering
  legs = wood 5 | feet, leg, base | what it stands on
coat rack; coat stand, hat stand, hall tree
  pole = wood 4, steel 3 | post, stand, column | the tall upright
  hooks = steel 4, brass 2, wood 1 | pegs, arms, hook | what the coats hang on
  base = cast iron 3, wood 3, marble 1 | foot, stand, feet | the heavy part on the floor
high chair; baby chair, feeding chair, booster seat
  seat = abs plastic 4, wood 3 | chair seat, sitting surface, bucket | the part the child sits in
  tray = abs plastic 5 | table, top, shelf | the tray in front
  legs = steel 3, wood 3, aluminium 2 | frame, supports, leg | what it stands on
hammock; hanging bed, swing bed, rope bed
  bed = nylon 4, plush fabric 4 | net, sling, fabric | the part you lie in
  ropes = nylon 5 | cords, ropes and rings, suspension | what it hangs from
tv stand; tv cabinet, media console, entertainment unit
  top = wood 4, glass 2 | surface, tabletop, shelf | the flat top
  body = wood 5, steel 1 | cabinet, carcass, frame | the box below
@toys
toy train; train set, wooden train, model train
  engine = wood 4, steel 2, abs plastic 2 | locomotive, loco, cab | the front car that pulls
  wagons = wood 4, abs plastic 3 | cars, carriages, coaches | the cars behind it
  wheels = wood 3, abs plastic 3, steel 2 | wheel, tyres, rollers | what it rolls on
action figure; toy soldier, superhero figure, figurine toy
  figure = pvc 5, abs plastic 3 | body, torso, statue | the little figure
  cape = plush fabric 5 | cloak, costume, clothes | what it wears
water gun; squirt gun, water pistol, super soaker
  body = abs plastic 6 | gun, shell, housing | the plastic gun
  water = water 6 | contents, tank water, liquid | what is inside it
bouncy ball; rubber ball, super ball, high-bounce ball
  ball = rubber 6 | sphere, body, orb | the whole ball
jump rope; skipping rope, skip rope, jumping rope
  rope = pvc 4, nylon 3 | cord, line, cable | the long cord you swing
  handles = abs plastic 4, wood 2, foam 1 | grips, handle, ends | what you hold
rubik's cube; puzzle cube, magic cube, speed cube
  cube = abs plastic 6 | body, pieces, cubies | the twisting cube
puppet; hand puppet, glove puppet, sock puppet
  body = plush fabric 6 | glove, sock, sleeve | the soft body your hand goes in
  eyes = abs plastic 4, plush fabric 2 | buttons, eye, googly eyes | what it looks with
kaleidoscope; toy telescope, spyglass toy, peep tube
  tube = abs plastic 3, cardboard 0, steel 1, brass 1 | body, barrel, shell | the tube you look through
  lens = glass 4, acrylic 3 | mirror, eyepiece, window | the clear part at the end
@sports
tennis ball; squash ball, padel ball, tennis balls
  ball = rubber 5, plush fabric 1 | core, body, felt | the fuzzy ball
baseball; softball, cricket ball, hardball
  core = cork 4, rubber 3 | center, inside, pill | the hard middle
  cover = leather 6 | hide, skin, seams | the stitched outside
bowling ball; ten-pin ball, bowling bowl, candlepin ball
  ball = polycarbonate 3, abs plastic 3, rubber 1 | shell, body, coverstock | the heavy ball
golf ball; golfball, practice ball, range ball
  ball = rubber 4, abs plastic 2 | core, body, cover | the dimpled ball
hockey puck; ice hockey puck, puck, street puck
  puck = rubber 6 | disc, body, disk | the flat black disc
ping pong paddle; table tennis bat, ping-pong racket, paddle
  blade = wood 6 | face, head, paddle blade | the flat round part
  rubber = rubber 6 | pad, rubber sheet, sponge face | the sheet on the face
  handle = wood 6 | grip, shaft, stem | the part you hold
ice skate; skate, figure skate, hockey skate
  boot = leather 5, nylon 2 | shoe, upper, shell | the part your foot goes in
  blade = stainless steel 5, steel 2 | runner, edge, skate blade | the thin edge it glides on
roller skate; rollerblade, inline skate, quad skate
  boot = leather 3, abs plastic 3, nylon 1 | shoe, upper, shell | the part your foot goes in
  wheels = polypropylene 3, rubber 3 | wheel, rollers, casters | what it rolls on
  frame = aluminium 4, abs plastic 3 | plate, chassis, base | what holds the wheels
surfboard; surf board, longboard surfboard, paddle board
  board = foam 4, carbon fiber 4 | deck, body, blank | the long board you stand on
  fin = carbon fiber 4, abs plastic 3 | fins, keel, skeg | the small blade underneath
punching bag; heavy bag, boxing bag, punch bag
  bag = leather 4, pvc 3 | cover, shell, skin | the outside you punch
  filling = plush fabric 3, sand 3, foam 1 | stuffing, contents, padding | what fills it
archery bow; bow, recurve bow, longbow
  limbs = wood 3, carbon fiber 4 | arms, limb, staves | the bending arms
  string = nylon 6 | bowstring, cord, line | the cord you draw back
  grip = wood 4, abs plastic 2 | riser, handle, handle grip | the part you hold
dart; darts, throwing dart, steel-tip dart
  barrel = brass 3, nickel 2, steel 2 | body, grip, shaft | the weighted middle
  tip = steel 6 | point, needle, spike | the sharp point
  flight = polypropylene 4, nylon 2 | fins, wings, feathers | the little wings at the back
swim goggles; goggles, swimming goggles, ski goggles
  lenses = polycarbonate 5, acrylic 2 | lens, eyepieces, glasses | the clear parts you see through
  strap = silicone 5, rubber 2 | band, headband, elastic | what holds them on
@food
orange; mandarin, clementine, tangerine
  peel = plant tissue 6 | skin, rind, zest | the outside you peel off
  flesh = plant tissue 5, water 1 | segments, pulp, fruit | the juicy inside
tomato; cherry tomato, plum tomato, beef tomato
  flesh = plant tissue 5, water 1 | body, fruit, pulp | the soft red fruit
  stem = plant tissue 6 | stalk, calyx, top | the green top
potato; spud, baked potato, sweet potato
  flesh = plant tissue 6 | body, inside, tuber | the firm inside
  skin = plant tissue 6 | peel, jacket, outside | the thin outside
cucumber; gherkin, courgette, zucchini
  flesh = plant tissue 5, water 1 | body, inside, pulp | the crisp inside
  skin = plant tissue 6 | peel, rind, outside | the green outside
coconut; coconut shell, whole coconut, coco
  shell = wood 4, bone 1 | husk, outside, hull | the hard hairy outside
  flesh = plant tissue 5 | meat, copra, kernel | the white inside
  water = water 5, milk 2 | coconut water, juice, liquid | the liquid inside
pumpkin; squash, gourd, jack-o'-lantern
  rind = plant tissue 6, wood 1 | shell, skin, outside | the hard orange outside
  flesh = plant tissue 6 | pulp, inside, meat | the soft inside
  stem = wood 4, plant tissue 3 | stalk, handle, top | the short top stalk
corn cob; corn on the cob, ear of corn, maize cob
  kernels = plant tissue 5, rice 1 | grains, corn, seeds | the yellow bits you eat
  cob = plant tissue 5, wood 1 | core, stalk, center | the hard core
donut; doughnut, ring doughnut, cruller
  dough = foam 4, dough 3 | ring, body, cake | the soft fried ring
  glaze = sugar 3, gelatin 2, butter 1 | icing, frosting, coating | what covers it
croissant; pastry, danish, pain au chocolat
  pastry = foam 4, dough 3 | body, layers, crumb | the flaky body
cookie; biscuit, chocolate chip cookie, shortbread
  cookie = dough 4, sugar 2 | biscuit, body, disc | the whole cookie
  chips = wax 4, butter 1 | chocolate chips, chunks, pieces | the bits in it
sandwich; sub, burger, panini
  bread = foam 5, dough 1 | bun, slices, roll | the outside you hold
  filling = butter 3, plant tissue 2, gelatin 1 | contents, inside, middle | what is between the slices
lollipop; lolly, sucker, candy stick
  candy = sugar 4, gummy candy 2, glass 0 | sweet, head, ball | the hard sweet on top
  stick = abs plastic 3, wood 3 | handle, stem, rod | what you hold it by
strawberry; berry, raspberry, wild strawberry
  fruit = plant tissue 6 | berry, flesh, body | the red fruit
  leaves = plant tissue 6 | calyx, top, green top | the little green top
tofu block; tofu, bean curd, silken tofu
  tofu = gelatin 4, foam 1 | block, curd, body | the soft white block
bowl of soup; soup, bowl of stew, broth
  bowl = ceramic 6 | dish, vessel, basin | the round dish
  soup = water 5, milk 1 | broth, contents, liquid | what is inside it
@containers
spray bottle; squirt bottle, mister, plant mister
  bottle = polypropylene 4, abs plastic 2 | body, container, reservoir | the container
  trigger = abs plastic 5 | nozzle, sprayer, spray head | the part you squeeze
  water = water 6 | contents, liquid, fill | what is inside it
jerrycan; fuel can, gas can, petrol can
  can = polypropylene 4, steel 3 | body, container, tank | the container
  fuel = olive oil 4, water 2 | petrol, contents, liquid | what is inside it
cooler box; cool box, ice chest, cooler
  box = polypropylene 4, abs plastic 3 | body, shell, tub | the insulated box
  lid = polypropylene 4, abs plastic 3 | top, cover, cap | the top that closes it
  ice = ice 5, water 1 | ice packs, contents, ice cubes | what keeps it cold
lunch box; lunchbox, bento box, lunch pail
  box = polypropylene 4, abs plastic 2, stainless steel 2 | container, body, tub | the container
  lid = polypropylene 4, abs plastic 2 | top, cover, cap | the top
  food = rice 3, dough 2 | lunch, contents, meal | what is inside it
wine barrel; barrel, cask, keg
  staves = oak 5, wood 2 | body, wall, planks | the curved boards
  hoops = steel 5, cast iron 2 | bands, rings, hoop | the rings round it
  wine = water 6 | contents, liquid, drink | what is inside it
sack of flour; flour bag, bag of flour, sack
  sack = plush fabric 4, nylon 2 | bag, cloth, paper bag | the bag
  flour = sugar 3, sand 2, rice 1 | contents, powder, filling | what is inside it
perfume bottle; scent bottle, cologne bottle, atomizer
  bottle = glass 6 | body, flask, vial | the glass bottle
  cap = abs plastic 3, glass 2, brass 1 | lid, top, stopper | what closes it
  perfume = water 6 | scent, contents, liquid | what is inside it
gas cylinder; gas bottle, propane tank, scuba tank
  cylinder = steel 5, aluminium 3 | tank, body, shell | the pressure vessel
  valve = brass 5, steel 1 | tap, regulator, head | the tap on top
crate; wooden crate, shipping crate, fruit crate
  crate = wood 5, pine 2, polypropylene 1 | box, slats, body | the box of slats
  contents = plant tissue 3, rice 2 | fruit, load, produce | what is inside it
@garden
garden fork; digging fork, pitchfork, spading fork
  tines = steel 6 | prongs, fork head, points | the pointed prongs
  handle = wood 5, steel 1, abs plastic 1 | shaft, grip, haft | the long part you hold
hoe; garden hoe, dutch hoe, draw hoe
  blade = steel 6 | head, hoe blade, edge | the flat end that scrapes the soil
  handle = wood 5, aluminium 1 | shaft, pole, haft | the long part you hold
lawn mower; lawnmower, push mower, mower
  deck = steel 4, abs plastic 3 | body, housing, shell | the body over the blade
  blade = steel 6 | cutter, knife, rotor | the spinning blade underneath
  wheels = abs plastic 4, rubber 3 | wheel, tyres, rollers | what it rolls on
sprinkler; lawn sprinkler, garden sprinkler, sprinkler head
  body = abs plastic 5, brass 2 | head, base, housing | the part that spins or sprays
  water = water 6 | spray, jet, contents | what comes out
bird bath; birdbath, bird bath bowl, water bowl
  basin = concrete 4, ceramic 2, granite 1 | bowl, dish, top | the shallow bowl
  pedestal = concrete 5, granite 1 | stand, base, column | the column that holds it up
  water = water 6 | contents, liquid, pool | what is in the bowl
compost bin; composter, compost heap, compost bin box
  bin = polypropylene 4, wood 3 | box, body, container | the container
  compost = soil 6 | contents, waste, humus | what is inside it
scarecrow; straw man, scare crow, field guard
  body = plush fabric 4, plant tissue 3 | clothes, coat, stuffing | the stuffed figure
  post = wood 6 | pole, stake, stick | what holds it up
seed tray; seedling tray, propagator, plug tray
  tray = polypropylene 5, abs plastic 2 | cells, body, base | the shallow tray
  soil = soil 6 | compost, contents, earth | what the seeds are in
@bathroom
shower head; showerhead, shower rose, rain shower
  head = stainless steel 3, abs plastic 4, brass 1 | face, nozzle plate, rose | the part the water comes from
  arm = stainless steel 4, brass 3 | pipe, stem, neck | the pipe that holds it
towel; bath towel, hand towel, beach towel
  towel = plush fabric 6 | cloth, fabric, terry | the soft cloth
bath mat; shower mat, bathroom rug, bath rug
  mat = plush fabric 4, rubber 2, foam 1 | rug, pad, surface | the soft mat on the floor
toothpaste tube; toothpaste, tube of toothpaste, paste tube
  tube = polypropylene 4, tin 1 | body, casing, squeeze tube | the squeezable tube
  cap = polypropylene 5 | lid, top, nozzle | the screw cap
  paste = gelatin 3, clay 3 | toothpaste, contents, gel | what is inside it
faucet; tap, water tap, mixer tap
  body = brass 4, stainless steel 3 | spout, tap body, neck | the part the water comes from
  handle = stainless steel 4, brass 2, ceramic 1 | lever, knob, handles | what you turn
shower curtain; bath curtain, curtain, shower screen
  curtain = pvc 4, nylon 3 | sheet, fabric, liner | the hanging sheet
  rings = abs plastic 4, stainless steel 2 | hooks, ring, loops | what it hangs from
hair dryer; hairdryer, blow dryer, blower
  body = abs plastic 6 | housing, barrel, shell | the body with the fan
  handle = abs plastic 5, rubber 1 | grip, hilt, hand grip | the part you hold
nail clipper; nail clippers, nail cutter, clippers
  jaws = stainless steel 6 | blades, cutters, edges | the parts that cut
  lever = stainless steel 6 | arm, handle, press | what you press
soap dish; soap holder, soap tray, soap saucer
  dish = ceramic 5, stainless steel 2, abs plastic 2 | tray, holder, base | the little tray
@office
paper clip; paperclip, clip, binder clip
  clip = steel 6 | wire, loop, clasp | the bent wire
notebook; notepad, exercise book, journal
  cover = leather 2, plush fabric 2, abs plastic 2, paper 0 | covers, front, binding | the outside
  pages = plush fabric 2, wood 2, paper 0 | paper, sheets, leaves | the sheets inside
  spiral = steel 5 | wire, coil, ring binding | the wire that binds it
eraser; rubber eraser, pencil eraser, rubber block eraser
  eraser = rubber 5, pvc 2 | block, body, nub | the soft block
calculator; pocket calculator, adding machine, desk calculator
  case = abs plastic 6 | body, housing, shell | the outside
  buttons = abs plastic 4, rubber 3 | keys, keypad, button | what you press
  screen = glass 3, acrylic 3 | display, window, lcd | where the numbers show
laptop; notebook computer, laptop computer, netbook
  lid = aluminium 4, abs plastic 3 | cover, top, shell | the top with the screen
  screen = glass 6 | display, monitor, panel | what you look at
  base = aluminium 4, abs plastic 3 | body, keyboard deck, bottom | the part with the keys
smartphone; phone, mobile phone, cell phone
  screen = glass 6 | display, touchscreen, front | the glass front
  body = aluminium 4, glass 2, abs plastic 2 | frame, case, back | the frame and back
hole punch; paper punch, punch, hole puncher
  body = steel 5, abs plastic 2 | base, frame, housing | the heavy body
  lever = steel 4, abs plastic 3 | handle, arm, press | what you press
tape dispenser; tape holder, sellotape dispenser, scotch dispenser
  body = abs plastic 4, cast iron 2 | base, holder, shell | the weighted holder
  blade = steel 6 | cutter, teeth, edge | the toothed edge that cuts the tape
globe; desk globe, world globe, terrestrial globe
  sphere = abs plastic 4, cardboard 0, acrylic 1 | ball, globe, earth | the round map
  stand = wood 3, brass 3, abs plastic 2 | base, meridian, frame | what holds it
@vehicle parts
headlight; headlamp, car headlight, front light
  lens = polycarbonate 5, glass 2 | cover, lens cover, window | the clear front
  housing = abs plastic 4, aluminium 2 | body, shell, casing | the back that holds the bulb
windshield; windscreen, front window, windshield glass
  glass = glass 6 | pane, screen, panel | the big clear pane
  frame = rubber 4, steel 2 | seal, gasket, surround | what holds it in
exhaust pipe; tailpipe, muffler, exhaust
  pipe = steel 4, stainless steel 4 | tube, tailpipe, silencer | the metal tube
car battery; battery, accumulator, lead-acid battery
  case = polypropylene 5 | box, casing, shell | the plastic box
  plates = lead 6 | grid, cells, electrodes | the heavy plates inside
  acid = water 6 | electrolyte, liquid, contents | the liquid inside
spark plug; sparking plug, ignition plug, plug
  insulator = ceramic 6 | porcelain body, body, ceramic | the white middle
  shell = steel 6 | body, thread, hex | the threaded metal part
license plate; number plate, registration plate, licence plate
  plate = aluminium 5, steel 2, abs plastic 1 | sign, panel, tag | the flat sign
seat belt; safety belt, seatbelt, lap belt
  strap = nylon 6 | webbing, belt, band | the woven strap
  buckle = steel 4, abs plastic 3 | clasp, latch, tongue | the metal tongue and lock
gear stick; gear lever, gear shift, shifter
  knob = abs plastic 3, leather 2, wood 1, aluminium 1 | handle, top, grip | the top you hold
  shaft = steel 6 | rod, stick, lever | the rod
coil spring; suspension spring, car spring, spring
  coil = steel 6 | spring, helix, spiral | the springy coil
radiator; car radiator, cooling radiator, heater core
  core = aluminium 5, copper 2 | fins, body, matrix | the finned middle
  coolant = water 6 | liquid, antifreeze, contents | what is inside it
@jewellery
cufflink; cuff link, cufflinks, shirt stud
  face = silver 3, gold 2, stainless steel 2 | front, head, top | the decorated front
  post = stainless steel 4, silver 2 | bar, toggle, back | the bar that goes through the cuff
tiara; diadem, circlet, headpiece
  band = silver 4, gold 2, brass 1 | frame, hoop, base | the curved metal band
  gems = glass 4, ceramic 1 | stones, jewels, crystals | the sparkling stones
pocket watch; fob watch, hunter watch, railroad watch
  case = gold 3, silver 3, brass 2 | body, shell, lid | the round metal case
  crystal = glass 6 | glass, face, lens | the clear cover
  chain = gold 3, silver 3, steel 1 | fob, links, strap | what it hangs from
hairpin; hair clip, barrette, bobby pin
  pin = steel 4, abs plastic 2, brass 1 | clip, prong, clasp | the part that holds the hair
  ornament = abs plastic 3, glass 2, silver 1 | decoration, jewel, top | the decorated top
jewelry box; jewellery box, trinket box, ring box
  box = wood 5, leather 1 | body, case, casket | the box
  lining = plush fabric 6 | velvet, cushion, inside | the soft inside
@instruments
saxophone; sax, alto sax, tenor saxophone
  body = brass 6 | tube, bell, horn | the curved metal tube
  keys = brass 4, nickel 2 | pads, buttons, levers | what your fingers press
  reed = bamboo 4, plant tissue 2, abs plastic 1 | mouthpiece, cane, reed tip | the thin blade you blow on
cello; violoncello, double bass, bass fiddle
  body = wood 6 | soundbox, belly, box | the big hollow body
  strings = steel 5, nylon 1 | string, wires, gut | what you bow
  neck = wood 6 | fingerboard, scroll, stem | the long part you finger
ukulele; uke, banjo, mandolin
  body = wood 6 | soundbox, box, bowl | the hollow body
  strings = nylon 5, steel 1 | string, wires, gut | what you pluck
  neck = wood 6 | fingerboard, fretboard, stem | the long part you finger
tuba; sousaphone, euphonium, french horn
  tubing = brass 6 | tube, body, pipes | the coiled metal tube
  bell = brass 6 | flare, horn, mouth | the wide opening
tambourine; timbrel, hand drum, frame drum
  frame = wood 4, abs plastic 3 | hoop, ring, shell | the round frame
  jingles = steel 4, brass 3 | zils, bells, cymbals | the little metal discs
  head = leather 4, abs plastic 2 | skin, membrane, drumhead | the stretched skin
maracas; maraca, shaker, rumba shaker
  head = wood 4, abs plastic 3 | shell, gourd, ball | the hollow ball
  beads = rice 5, gravel 1 | seeds, filling, contents | what rattles inside
  handle = wood 5 | grip, stick, stem | the part you hold
clarinet; oboe, bass clarinet, bassoon
  body = wood 5, abs plastic 2 | tube, bore, barrel | the long dark tube
  keys = nickel 4, silver 2 | rings, levers, pads | what your fingers press
trombone; slide trombone, bass trombone, sackbut
  slide = brass 6 | tube, tubing, outer slide | the part you push in and out
  bell = brass 6 | flare, horn, mouth | the wide opening
microphone; mic, vocal microphone, mike
  grille = steel 5 | mesh, head, cage | the round metal mesh
  body = aluminium 4, abs plastic 2 | handle, shaft, barrel | the part you hold
@other
eyeglasses; glasses, spectacles, reading glasses
  lenses = polycarbonate 4, glass 3 | lens, glass, optics | the clear parts you see through
  frame = acrylic 3, titanium 2, steel 1, abs plastic 1 | frames, rims, temples | what holds the lenses
wallet; purse, billfold, card holder
  wallet = leather 6, nylon 1 | body, case, pouch | the folding case
handbag; purse bag, tote bag, shoulder bag
  bag = leather 5, nylon 2, plush fabric 1 | body, shell, pouch | the bag
  strap = leather 5, nylon 2 | handle, shoulder strap, strap handle | what you carry it by
  clasp = brass 4, steel 2 | buckle, fastener, catch | the metal fastener
hat; baseball cap, sun hat, bobble hat
  crown = plush fabric 5, nylon 1 | body, top, dome | the part over your head
  brim = plush fabric 4, abs plastic 2 | peak, visor, bill | the edge that shades your eyes
rain boot; wellington boot, rubber boot, gumboot
  boot = rubber 6, pvc 2 | shaft, upper, body | the tall boot
  sole = rubber 6 | bottom, tread, outsole | what you walk on
sandal; flip-flop, slipper, thong
  sole = rubber 4, foam 3, cork 1 | footbed, base, bottom | what you walk on
  strap = leather 3, rubber 3, nylon 1 | straps, band, thong strap | what holds your foot
book; hardback, novel, paperback
  cover = plush fabric 2, leather 2, paper 0 | covers, binding, jacket | the outside
  pages = wood 3, paper 0 | paper, sheets, leaves | the sheets inside
alarm clock; clock, wall clock, desk clock
  case = abs plastic 4, wood 2, steel 1 | body, housing, frame | the outside
  face = glass 4, acrylic 2 | dial, cover, crystal | the clear cover over the hands
  hands = steel 3, brass 2, aluminium 1 | pointers, needles, arrows | what points at the time
traffic cone; road cone, safety cone, pylon
  cone = pvc 5, rubber 2 | body, shell, cone body | the tall cone
  base = rubber 5, pvc 2 | foot, bottom, square base | the flat heavy bottom
fire hydrant; hydrant, fireplug, water hydrant
  body = cast iron 6 | barrel, column, shell | the heavy post
  caps = cast iron 4, brass 2 | outlets, nozzle caps, cap | the covers on the outlets
mailbox; letter box, post box, letterbox
  box = steel 5, aluminium 2, wood 1 | body, case, shell | the box the letters go in
  post = wood 4, steel 3 | pole, stand, stake | what holds it up
wastebasket; rubbish bin, dustbin, trash bin
  bin = polypropylene 4, steel 3 | can, body, container | the container
  lid = polypropylene 4, steel 3 | cover, top, cap | the top that closes it
  trash = plush fabric 2, plant tissue 2, rice 1 | rubbish, garbage, contents | what is inside it
rope; cord, line, hawser
  rope = nylon 4, plant tissue 2 | strands, cord, cable | the twisted strands
tent; camping tent, dome tent, pup tent
  canvas = nylon 5, plush fabric 2 | fabric, fly, shell | the cloth walls
  poles = aluminium 4, carbon fiber 2 | frame, pole, struts | what holds it up
light bulb; bulb, lamp bulb, lightbulb
  glass = glass 6 | bulb, globe, envelope | the clear round part
  base = aluminium 4, brass 2 | cap, screw, socket | the threaded metal end
coin; penny, quarter, dime
  coin = copper 3, nickel 3, brass 2 | disc, face, body | the small metal disc
doorknob; door handle, knob, door knob
  knob = brass 4, stainless steel 3, ceramic 1 | handle, grip, ball | what you turn
  plate = brass 4, stainless steel 3 | rose, backplate, escutcheon | the plate behind it
door; front door, wooden door, interior door
  panel = wood 5, steel 1, glass 1 | slab, leaf, body | the big flat part
  handle = brass 3, stainless steel 3 | knob, handle set, lever | what you open it by
  hinges = steel 5, brass 2 | hinge, pivots, knuckles | what it swings on
window; window pane, sash window, glass window
  pane = glass 6 | glass, glazing, panel | the clear part
  frame = wood 3, pvc 3, aluminium 2 | sash, casing, surround | what holds the glass
"""

#: Families of related objects among the categories above (added to ``objects.FAMILIES``).
FAMILIES: tuple[tuple[str, ...], ...] = (
    ("hacksaw", "file", "tin snips"),
    ("hand plane", "workbench"),
    ("soldering iron", "socket wrench"),
    ("can opener", "garlic press", "bottle opener"),
    ("blender", "toaster"),
    ("casserole dish", "soup tureen", "bowl of soup"),
    ("filing cabinet", "tv stand"),
    ("bean bag", "ottoman"),
    ("toy train", "action figure", "puppet"),
    ("bouncy ball", "tennis ball", "baseball", "golf ball", "bowling ball"),
    ("ice skate", "roller skate"),
    ("dart", "archery bow"),
    ("orange", "tomato", "potato", "cucumber", "coconut", "pumpkin", "corn cob", "strawberry"),
    ("donut", "croissant", "cookie", "sandwich"),
    ("spray bottle", "perfume bottle", "jerrycan"),
    ("cooler box", "lunch box", "crate"),
    ("garden fork", "hoe"),
    ("bird bath", "compost bin", "seed tray"),
    ("shower head", "faucet"),
    ("towel", "bath mat", "shower curtain"),
    ("calculator", "laptop", "smartphone"),
    ("paper clip", "hole punch", "tape dispenser"),
    ("headlight", "windshield", "license plate"),
    ("exhaust pipe", "radiator", "coil spring"),
    ("cufflink", "tiara", "hairpin"),
    ("saxophone", "tuba", "trombone", "clarinet"),
    ("cello", "ukulele"),
    ("tambourine", "maracas"),
    ("eyeglasses", "swim goggles"),
    ("wallet", "handbag"),
    ("hat", "rain boot", "sandal"),
    ("traffic cone", "fire hydrant", "mailbox"),
    ("door", "window", "doorknob"),
)
